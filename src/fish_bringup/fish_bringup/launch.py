"""The names the benches and tests used before launch.py was split: the process manager is
fish_bringup.runner, the shared script options fish_bringup.cli, the graphs fish_bringup.graphs and
one episode fish_bringup.session. New code imports from those."""

from .cli import STARTS, parse_set, parse_start, script_main  # noqa: F401
from .graphs import CONTROLLERS, put_param  # noqa: F401
from .runner import (  # noqa: F401
    Graph,
    LaunchError,
    NodeProcess,
    find_executable,
    install_prefixes,
    ros_env,
    use_env_here,
)
from .session import bag_counts, prepare_bag  # noqa: F401
