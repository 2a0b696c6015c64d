"""Collaboration modules: how an agent's map H_i is made from the maps it receives.

Every module has ``forward(maps, agent_mask, exchange) -> CollabResult`` with ``maps``
FloatTensor[B, A, C, h, w] (each agent's own encoder map, zeros for absent agents),
``agent_mask`` BoolTensor[B, A] and ``exchange`` the channel (`models.channel`):
``exchange(maps) -> FloatTensor[B, A(i), A(j), C, h, w]``, agent j's message in agent i's
frame, its own map on the diagonal, zeros unless both are present.
"""

from models.collaboration.base import CollabResult, Exchange

__all__ = ["CollabResult", "Exchange"]
