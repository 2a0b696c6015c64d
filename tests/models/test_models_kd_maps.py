"""The KD maps (H, M1, M2, ...) are the maps after collaboration, whatever the message level.

Until session 12 "M1" was decoder stage 1 whatever the level: with the message on 1/4 (the
`cpu` config) that stage decodes the agent's own deeper levels only, so KD on it asked a
single view to reproduce the teacher's holistic map. These tests failed then.
"""

import dataclasses

import pytest
import torch
from models_fixtures import tiny_config

from models.backbone import post_collaboration_maps
from models.config import BackboneConfig
from models.registry import build_model


def _disconet(collab_level: int) -> torch.nn.Module:
    backbone = BackboneConfig(grid_size=32, widths=(4, 8, 16, 32, 64), collab_level=collab_level)
    torch.manual_seed(0)
    return build_model("disconet", config=dataclasses.replace(tiny_config(), backbone=backbone))


def test_the_decoder_maps_are_numbered_from_the_first_stage_after_the_fusion():
    assert post_collaboration_maps(3) == {"H": 3, "M1": 3, "M2": 2, "M3": 1, "M4": 0}  # paper
    assert post_collaboration_maps(2) == {"H": 2, "M1": 2, "M2": 1, "M3": 0}  # cpu
    assert post_collaboration_maps(4) == {"H": 4, "M1": 3, "M2": 2, "M3": 1, "M4": 0}


@pytest.mark.parametrize("collab_level", [2, 3])
def test_every_kd_map_of_the_ego_depends_on_a_partners_scan(collab_level):
    model = _disconet(collab_level).eval()
    g = torch.Generator().manual_seed(1)
    bev = (torch.rand(1, 2, 13, 32, 32, generator=g) > 0.9).float()
    mask = torch.ones(1, 2, dtype=torch.bool)
    transforms = torch.eye(4).expand(1, 2, 2, 4, 4).clone()  # co-located: full overlap
    changed = bev.clone()
    changed[0, 1] = (torch.rand(13, 32, 32, generator=g) > 0.9).float()
    with torch.no_grad():
        before = model(bev, mask, transforms).features
        after = model(changed, mask, transforms).features
    maps = post_collaboration_maps(collab_level)
    assert set(before) == {"F", *maps}
    for name, level in maps.items():
        assert before[name].shape[-1] == 32 // 2**level, name
        assert not torch.equal(before[name][0, 0], after[name][0, 0]), name
    torch.testing.assert_close(before["F"][0, 0], after["F"][0, 0])  # the ego's own map
