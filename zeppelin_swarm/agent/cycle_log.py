"""The record a planner keeps of its cycles: one dict per cycle (lag, waits, peers left out,
step times, mode, template, target, agreement, hold reason, misses), the counts of the exit
line, and the changes worth a log line (a HOLD and its reason, peers lost, back or dead).

Plain data: the planner node writes the records to its ``timing_file`` and logs the changes;
nothing here knows a clock or a logger.
"""
from collections import deque

import numpy as np

__all__ = ['CycleLog']


class CycleLog:
    """Records of one agent's cycles.

    Parameters
    ----------
    settings : CycleSettings
        For ``peer_timeout`` and ``peer_dead`` in the messages.

    Attributes
    ----------
    records : list of dict
        One per started cycle, decided or missed.
    counts : dict
        ``cycles``, ``deadline_misses``, ``left_out``, ``late``, ``merged_late``, ``skipped``,
        ``stopped``.
    """

    def __init__(self, settings):
        self.settings = settings
        self.counts = dict(cycles=0, deadline_misses=0, left_out=0, late=0, merged_late=0,
                           skipped=0, stopped=0)
        self.records = []
        self.rec = None
        self._proposal_ms = deque(maxlen=8)   # ms of the last decided cycles' proposals
        self._hold_reason = None
        self._lost = self._dead = frozenset()
        self._joining = False

    def started(self, cycle, lag_ms):
        """Cycle ``cycle`` started ``lag_ms`` after its t0."""
        self.rec = dict(cycle=cycle, lag_ms=lag_ms, wait_ms=0.0, left_out=[], miss=False)
        self.counts['cycles'] += 1

    def skipped(self):
        self.counts['skipped'] += 1

    def round_closed(self, k, wait_ms, missing):
        """Round ``k`` closed after ``wait_ms``, ``missing`` in-neighbours left out of it."""
        self.rec['wait_ms'] += wait_ms
        if missing:
            self.counts['left_out'] += len(missing)
            self.rec['left_out'].append([k, sorted(missing)])

    def proposal_too_late(self, left_s):
        """Whether a proposal taking the median of the last ones would end after ``left_s``
        [s]; if so the estimate ages out (a later cycle tries again)."""
        if not self._proposal_ms or 1e-3 * float(np.median(self._proposal_ms)) <= left_s:
            return False
        self._proposal_ms.popleft()
        return True

    def _step_times(self, machine):
        rec = self.rec
        rec.update({k: float(v) for k, v in machine.run.timings.items()})
        if 'proposal_ms' in rec:
            self._proposal_ms.append(rec['proposal_ms'])
        return rec

    def missed(self, machine, round_, target):
        """The cycle in progress was abandoned in round ``round_`` (``target``: the index of
        the current target)."""
        self.counts['deadline_misses'] += 1
        rec = self._step_times(machine)
        rec.update(miss=True, round=round_, mode=machine.mode.name.lower(),
                   formation=machine.formation or '', target=target)
        self.records.append(rec)

    def decided(self, machine, cycle_ms, target):
        """The cycle in progress was decided ``cycle_ms`` after its t0. Returns the changes to
        log, ``[(level, text)]`` with level ``'info'``, ``'warn'`` or ``'error'``."""
        out, live, s = machine.outcome, machine.liveness, self.settings
        cycle = out.cycle
        rec = self._step_times(machine)
        rec['cycle_ms'] = cycle_ms
        rec.update(mode=machine.mode.name.lower(), formation=machine.formation or '',
                   target=target, agreed=[out.agreed.agent_id, out.agreed.cost])
        lines = []
        if out.hold_reason is not None:
            rec['hold_reason'] = out.hold_reason
        if out.hold_reason != self._hold_reason:      # each change, not every cycle
            lines.append(('warn', f'cycle {cycle}: HOLD, {out.hold_reason}')
                         if out.hold_reason is not None
                         else ('info', f'cycle {cycle}: {machine.mode.name.lower()} again'))
            self._hold_reason = out.hold_reason
        if live.lost != self._lost:                    # a peer lost or back
            gone, back = sorted(live.lost - self._lost), sorted(self._lost - live.lost)
            unheard = [j for j in gone if j in live.unheard]
            gone = [j for j in gone if j not in live.unheard]
            if unheard:
                lines.append(('warn', f'cycle {cycle}: peer(s) {unheard} not heard since this '
                              'planner started cycling: proposing a stop until they are'))
            if gone:
                lines.append(('warn', f'cycle {cycle}: peer(s) {gone} lost (nothing heard for '
                              f'{s.peer_timeout:g} s): proposing a stop of the swarm'))
            if back:
                lines.append(('info', f'cycle {cycle}: peer(s) {back} heard again'))
            self._lost = live.lost
        if live.dead - self._dead:
            lines.append(('error', f'cycle {cycle}: peer(s) {sorted(live.dead - self._dead)} '
                          f'lost for more than {s.peer_dead:g} s: the swarm stays stopped; '
                          'land it'))
        if self._dead - live.dead:          # revived: its planner started again
            lines.append(('warn', f'cycle {cycle}: peer(s) {sorted(self._dead - live.dead)} '
                          'started again: no longer dead'))
        self._dead = live.dead
        if machine.joining:
            rec['joining'] = True
        if machine.joining != self._joining:
            lines.append(('warn', f'cycle {cycle}: joining the swarm in flight') if machine.joining
                         else ('info', f'cycle {cycle}: joined the swarm: on its slot, '
                               'flying formation'))
            self._joining = machine.joining
        if out.stopped:
            rec['stopped'] = True
            self.counts['stopped'] += 1
        self.records.append(rec)
        return lines
