"""What a bench row is said to send per frame (`benchmark.scoring.row_bytes_per_frame`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from benchmark.configs import get_config
from benchmark.plan import JobFactory, plan_rows
from benchmark.scoring import row_bytes_per_frame
from models.bandwidth import BOX_BYTES, POINT_BYTES, message_bytes_per_frame


def test_each_row_sends_its_points_its_message_or_its_boxes() -> None:
    """Early fusion: the mean point count, rounded; "+ late": the boxes on top (upper-bound +
    late sends both); intermediate: its message; the lower-bound alone: nothing."""
    rows = {r.key: r for r in plan_rows("all", JobFactory(get_config("smoke"), "d"))}
    sent = {key: row_bytes_per_frame(row, 1000.6, 3.6) for key, row in rows.items()}
    assert sent["upper-bound"] == 1001 * POINT_BYTES
    assert sent["upper-bound+late"] == 1001 * POINT_BYTES + 4 * BOX_BYTES
    assert sent["lower-bound+late"] == 4 * BOX_BYTES
    assert sent["lower-bound"] == 0
    mc = rows["v2vnet"].job.model_config
    assert sent["v2vnet"] == message_bytes_per_frame("v2vnet", config=mc) > 0
    assert sent["disconet-r16"] * 16 == sent["disconet"]


def test_the_showcase_is_the_first_early_frame_with_the_most_cars() -> None:
    """The pictures show the early test frame whose first agent has the most cars only partners
    see, then the most ground truth; a tie goes to the earlier frame, and only the first `limit`
    frames are looked at."""
    from benchmark.scoring import _showcase_frame

    cars = [1, 3, 0, 3, 2, 9]
    agents = [2, 3, 2, 2, 4, 2]

    class Frames:
        def __len__(self) -> int:
            return len(cars)

        def frame_labels(self, i: int) -> SimpleNamespace:
            return SimpleNamespace(
                boxes_of=lambda agent: [None] * cars[i] if agent == 0 else [],
                num_agents=agents[i],
            )

    assert _showcase_frame(Frames(), limit=5) == 1  # frames 1 and 3 tie: the earlier
    assert _showcase_frame(Frames()) == 5
    # one mask per (frame, agent) entry; frame 4's first agent has two hidden cars, frame 3's
    # second agent (not the one pictured) three
    masks = [
        np.zeros(cars[i] if k == 0 else 4, dtype=bool) for i in range(6) for k in range(agents[i])
    ]
    entry = {
        (i, k): n for n, (i, k) in enumerate((i, k) for i in range(6) for k in range(agents[i]))
    }
    masks[entry[4, 0]][:2] = True
    masks[entry[3, 1]][:3] = True
    masks[entry[1, 0]][:1] = True
    assert _showcase_frame(Frames(), masks) == 4
    assert _showcase_frame(Frames(), masks, limit=4) == 1
