"""When a topic's two ends are matched: the one test every probe, monitor and gate in the graph asks
before it relies on not missing a message.

Discovered is not matched. A name in the graph (`count_publishers`, `get_topic_names_and_types`) says
that some participant announced an endpoint; only a match between this node's own publisher or
subscription and the other side means a message published from now on reaches it. DDS delivers
nothing retroactively on a volatile topic: a message published before the match is lost to that
subscriber. And a match is seen from each side at its own time: a subscription that counts a matched
publisher only says that this node has taken the publisher's announcement; the publisher takes the
subscription's a moment before or after. So a node that must not lose the first message holds its
output until its *own publisher* counts the subscribers it waits for (min_subscribers,
min_command_subscribers); a listener that must hear several publishers first waits until its own
subscriptions are matched (`matched` below) and only then lets them start (the start scripts' gate,
fish_bringup.session.open_gate: one more subscriber, announced after every one it waits for, so a
publisher that counts it has taken the announcements before it in order).
"""


def match_count(endpoint):
    """The matched peers of one endpoint: a publisher's subscriptions, or a subscription's publishers."""
    count = getattr(endpoint, 'get_subscription_count', None)
    return count() if count is not None else endpoint.get_publisher_count()


def matched(endpoints, least=1):
    """True when every endpoint (publisher or subscription) has at least `least` matched peers;
    `endpoints` may be a dict {endpoint: least} for counts of their own."""
    wanted = endpoints if isinstance(endpoints, dict) else {e: least for e in endpoints}
    return all(match_count(e) >= n for e, n in wanted.items())


def unmatched(endpoints, least=1):
    """The topic names of the endpoints `matched` waits for still (for a time-out's message)."""
    wanted = endpoints if isinstance(endpoints, dict) else {e: least for e in endpoints}
    return [e.topic_name for e, n in wanted.items() if match_count(e) < n]
