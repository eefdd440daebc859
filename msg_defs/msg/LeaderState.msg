# State w of the leader (1), dw/dt = S w, y_0 = -Q w. UAV model (18): w = [p, v, a, j] blocks.
std_msgs/Header header      # stamp: the time at which w holds
float64[] w                 # (s)
