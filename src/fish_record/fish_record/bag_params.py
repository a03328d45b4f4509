"""The parameters of recorder_node and player_node (one place for their defaults, units and ranges). No ROS here."""

from fish_core.schema import Param, Schema

from .bag import STORAGES

RECORDER = Schema('recorder', [
    Param('output', '', 'bag directory to create (never overwritten); empty: rosbag2_<date>-<time> in the working '
          'directory', unit='path', read_only=True),
    Param('storage', 'mcap', 'storage plugin', choices=tuple(sorted(STORAGES)), read_only=True),
    Param('topics', [], 'topics to record (relative names resolve in the node namespace); empty: every topic but '
          'exclude', items='str', any_length=True, read_only=True),
    Param('exclude', ['/rosout', '/parameter_events'], 'topics never recorded when recording every topic',
          any_length=True, read_only=True),
    Param('discovery_period', 0.1, 'how often to look for new topics', unit='wall s', lo=0.01, hi=10.0,
          read_only=True),
    Param('queue_depth', 1000, 'depth of each subscription', lo=1, hi=100000, read_only=True),
])

PLAYER = Schema('player', [
    Param('bag', '', 'rosbag2 directory to play (mcap or sqlite3; required)', unit='path', read_only=True),
    Param('rate', 1.0, 'playback speed factor', lo=0.01, hi=1000.0, read_only=True),
    Param('loop', False, 'start over at the end of the bag', read_only=True),
    Param('clock', False, "publish /clock with the bag's time (at clock_rate and before each message); a recorded "
          '/clock is then not replayed', read_only=True),
    Param('clock_rate', 100.0, '/clock rate between messages', unit='Hz (wall)', lo=1.0, hi=1000.0, read_only=True),
    Param('min_subscribers', 0, 'first wait until every played topic has this many subscribers', lo=0, hi=100,
          read_only=True),
    Param('start_delay', 0.5, 'then wait this long for subscribers to match before the first message',
          unit='wall s', lo=0.0, hi=60.0, read_only=True),
    Param('topics', [], 'topics to play; empty: all of the bag', items='str', any_length=True, read_only=True),
    Param('allow_partial', False, 'play a bag that cannot be read whole (a damaged chunk, a truncated or missing '
          'file, messages that do not deserialize, a topic that cannot be published): the readable messages, with '
          'a WARN saying how many are skipped; false: such a bag is refused at start ([fatal], exit 2)',
          read_only=True),
])
