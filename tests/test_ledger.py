"""The part ledger's conservation check: every kind of inconsistency it exists to catch."""

import numpy as np
import pytest

from trussim.envs.ledger import CARRIED, DEPOT, HELD, PLACED, ConservationError, PartLedger
from trussim.models.truss import load_structure


@pytest.fixture()
def ledger() -> PartLedger:
    truss = load_structure("a-bridge")
    led = PartLedger(truss, truss.part_types)
    first = led.types[int(led.part_type[0])]
    led.dispense(first, 0)  # deliverer0 carries a part
    led.dispense(first, 1)
    led.hand_over(1, 0)  # assembler0 holds one
    slot = int(np.flatnonzero(led.slot_type == led.part_type[0])[0])
    led.place(0, slot)
    led.dispense(first, 1)
    led.hand_over(1, 2)
    led.check()
    return led


def broken(led: PartLedger, what: str) -> None:
    carried = int(np.flatnonzero(led.status == CARRIED)[0])
    held = int(np.flatnonzero(led.status == HELD)[0])
    depot = int(np.flatnonzero(led.status == DEPOT)[0])
    if what == "status":
        led.status[depot] = 9
    elif what == "placed":
        led.slot_placed[np.flatnonzero(~led.slot_placed)[0]] = True
    elif what == "carrier":
        led.holder[carried] = -1
    elif what == "two parts":
        led.status[held], led.holder[held] = CARRIED, led.holder[carried]
    elif what == "index":
        led.holder[held] = 5
    elif what == "stock":
        led.status[depot] = PLACED
        led.slot_placed[np.flatnonzero(~led.slot_placed)[0]] = True


@pytest.mark.parametrize("what, message", [
    ("status", "do not add up"), ("placed", "placed parts and filled slots disagree"),
    ("carrier", "has no carrier"), ("two parts", "a robot has two parts (carried)"),
    ("index", "held index disagrees"), ("stock", "depot stock count disagrees")])
def test_check_catches(ledger: PartLedger, what: str, message: str) -> None:
    broken(ledger, what)
    with pytest.raises(ConservationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ledger.check()


def test_a_reconfiguration_is_finished_with_a_depot_part_on_the_way():
    """Every goal slot filled and no other: a part fetched from the depot does not hold the
    end back (as in a build from nothing); a part taken out of the structure does until it
    is put away."""
    truss = load_structure("a-bridge")
    n = len(truss.slots)
    led = PartLedger(truss, truss.part_types, spares=1, start=frozenset(range(n)),
                     goal=frozenset(range(n - 1)))
    assert not led.all_placed()  # (the last slot is still to empty)
    led.take_out(0, n - 1)
    assert not led.all_placed()  # in a hand
    led.pass_to(0, 0)
    assert not led.all_placed()  # on a cradle
    led.restock(0)
    assert led.all_placed()
    spare = led.types[int(led.part_type[-1])]
    assert led.dispense(spare, 1) is not None
    assert led.all_placed()  # a spare fetched as the work ended
