"""ament_python package zeppelin_swarm (also a plain pip package for machines without ROS 2)."""
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'zeppelin_swarm'

NODES = ['leader', 'follower', 'plant', 'planner', 'bridge', 'ops', 'container']
# The dependencies, listed once in requirements.txt (a ROS 2 user pip-installs that file).
REQUIRES = [line.strip() for line in
            (Path(__file__).resolve().parent / 'requirements.txt').read_text().splitlines()
            if line.strip() and not line.lstrip().startswith('#')]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    # Standard ROS 2 interface definitions the DDS backend parses (std_msgs/Header, ...).
    package_data={'zeppelin_swarm.ros': ['interfaces/*/msg/*.msg', 'interfaces/*/srv/*.srv',
                                        'cyclonedds_links.xml'],
                  # the live view's page (zeppelin-swarm view): HTML, CSS, JavaScript
                  'zeppelin_swarm.tools': ['view_static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        # The DDS backend derives its types from these .msg files (the only definition).
        ('share/' + package_name + '/msg_defs/msg', glob('msg_defs/msg/*.msg')),
        ('share/' + package_name + '/msg_defs/srv', glob('msg_defs/srv/*.srv')),
    ],
    python_requires='>=3.10',
    install_requires=REQUIRES,
    # import-linter: test/test_layers.py checks the layer contracts of .importlinter with it;
    # pytest-xdist: scripts/test.sh runs the tests that start no processes on two workers
    extras_require={'test': ['pytest>=8', 'pytest-timeout>=2.2', 'pytest-xdist>=3.5',
                              'import-linter>=2.1']},
    zip_safe=False,      # the .msg files are read from the installed tree
    maintainer='zeppelin_swarm developers',
    maintainer_email='dev@zeppelin-swarm.invalid',
    description='Multi-UAV formation flight with semi-global output consensus under '
                'position- and rate-limited actuators.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'zeppelin-swarm = zeppelin_swarm.cli:main',
        ] + [f'{n} = zeppelin_swarm.nodes.{n}:main' for n in NODES],
    },
)
