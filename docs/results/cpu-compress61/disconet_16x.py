"""DiscoNet(16) alone: `cpu`'s DiscoNet with its message compressed 16 times (paper Table 1's
"DiscoNet(16)"), as a method of its own so that one command trains just it (and reuses the
seed's teacher). A plugin (docs/models.md, "Your own method"), not a registered method: session
61's pre-registered series (prereg.md) is its only use. `bench all` trains the same network as
its "disconet-r16" row.

    v2xsim bench disconet-16x --plugin docs/results/cpu-compress61/disconet_16x.py --config cpu
"""

from __future__ import annotations

import dataclasses

from models.registry import METHODS, register_method

register_method(
    dataclasses.replace(
        METHODS["disconet"],
        name="disconet-16x",
        label="DiscoNet(16)",
        description="cpu's DiscoNet, its message compressed 16 times by the autoencoder",
        fixed_settings=(("compression_ratio", 16),),
    )
)
