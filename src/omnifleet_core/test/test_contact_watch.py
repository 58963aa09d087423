"""ContactWatch (omnifleet_core/sim/contact_watch.py): robot-robot contacts from poses that arrive one
robot at a time, once per contact, again only after the pair has separated."""
import math

import pytest

from omnifleet_core.sim.contact_watch import ContactWatch
from omnifleet_core.sim.contacts import ContactKind, parse_collision_line


def test_a_contact_is_reported_once_when_it_begins_and_again_after_separation():
    watch = ContactWatch(['robot1', 'robot2', 'robot3'])
    assert watch.update('robot3', 0.0, 5.0, 5.0) == []          # far away, never involved
    assert watch.update('robot1', 0.0, 0.0, 0.0) == []
    assert watch.update('robot2', 0.0, 1.0, 0.0) == []          # alone until both are known
    began = []
    for k in range(1, 200):                                     # robot2 drives at robot1: 0.2 m/s
        t = k * 0.02
        began += watch.update('robot2', t, 1.0 - 0.2 * t, 0.0)
        began += watch.update('robot1', t, 0.0, 0.0)
    assert len(began) == 1, began                               # pressing on is the same contact
    c = began[0]
    assert c.kind is ContactKind.ROBOT and {c.robot, c.other} == {0, 1}
    assert c.t_s == pytest.approx((1.0 - 0.30) / 0.2, abs=0.03)  # centres 2 R = 0.30 m apart
    assert c.closing_speed_mps == pytest.approx(0.2, abs=0.01)
    assert c.describe(watch.names).endswith('; not stopped (simulated apart)')
    line = parse_collision_line(c.describe(watch.names))
    assert line is not None and {line['robot'], line['other']} == {'robot1', 'robot2'}
    assert watch.update('robot1', 5.0, 0.0, 0.0) == []
    assert watch.update('robot2', 5.0, 0.31, 0.0) == []         # apart, but by less than 2 cm
    assert watch.update('robot2', 5.1, 0.29, 0.0) == []         # so this is the same contact
    assert watch.update('robot2', 5.2, 0.40, 0.0) == []         # separated
    assert len(watch.update('robot2', 5.3, 0.25, 0.0)) == 1     # a new contact


def test_a_robot_not_heard_for_max_age_is_no_obstacle_until_it_is_heard_again():
    # robot1's truth stops at (0, 0) (its link went dark); robot2 drives over that spot 1 s later:
    # nobody knows where robot1 is then, so that is no contact.
    watch = ContactWatch(['robot1', 'robot2'], max_age_s=0.5)
    watch.update('robot1', 0.0, 0.0, 0.0)
    assert watch.update('robot2', 1.0, 0.1, 0.0) == []
    assert watch.update('robot2', 1.1, 0.0, 0.0) == []
    # robot1 is heard again where it is, touching robot2: that is a contact.
    assert len(watch.update('robot1', 1.2, 0.2, 0.0)) == 1
    # Within max_age the last pose stands.
    watch = ContactWatch(['robot1', 'robot2'], max_age_s=0.5)
    watch.update('robot1', 0.0, 0.0, 0.0)
    assert len(watch.update('robot2', 0.4, 0.1, 0.0)) == 1
    with pytest.raises(ValueError, match='max_age_s'):
        ContactWatch(['a'], max_age_s=0.0)


def test_touching_is_no_contact_and_bad_input_is_refused_by_name():
    watch = ContactWatch(['a', 'b'])
    watch.update('a', 0.0, 0.0, 0.0)
    assert watch.update('b', 0.0, 0.30, 0.0) == []              # exactly two radii apart
    assert watch.update('b', 0.1, math.nan, 0.0) == []          # ignored, not a contact
    with pytest.raises(ValueError, match='robot .c. is not watched'):
        watch.update('c', 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='names'):
        ContactWatch(['a', 'a'])
    with pytest.raises(ValueError, match='radius_m'):
        ContactWatch(['a'], radius_m=math.inf)
