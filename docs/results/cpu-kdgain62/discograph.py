"""The DiscoGraph without KD: `cpu`'s DiscoNet trained without the teacher (paper Table 3's
"DiscoGraph, w/o KD"), as a method of its own so that one command trains just it. A plugin
(docs/models.md, "Your own method"), not a registered method: session 62's pre-registered
series (prereg.md) is its only use. `bench ablation-fusion` trains the same network as its
"disconet-nokd" row.

    v2xsim bench discograph --plugin docs/results/cpu-kdgain62/discograph.py --config cpu
"""

from __future__ import annotations

import dataclasses

from models.registry import METHODS, register_method

register_method(
    dataclasses.replace(
        METHODS["disconet"],
        name="discograph",
        label="DiscoGraph w/o KD",
        description="cpu's DiscoNet trained without knowledge distillation",
        uses_kd_default=False,
    )
)
