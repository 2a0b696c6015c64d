"""V2VNet at DiscoNet's bandwidth: `cpu`'s own-state V2VNet pinned to one message-passing
round, so it sends one map a frame, as DiscoNet does (`cpu`'s V2VNet sends three). A plugin
(docs/models.md, "Your own method"), not a registered method: session 60's pre-registered
series (prereg.md) is its only use.

    v2xsim bench v2vnet-1-round --plugin docs/results/cpu-rounds60/v2vnet_one_round.py --config cpu
"""

from __future__ import annotations

import dataclasses

from models.registry import METHODS, register_method

register_method(
    dataclasses.replace(
        METHODS["v2vnet"],
        name="v2vnet-1-round",
        label="V2VNet (1 round)",
        description="cpu's own-state V2VNet with one round of message passing: one map a frame",
        fixed_settings=(("v2v_rounds", 1),),
    )
)
