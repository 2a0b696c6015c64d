"""Collaboration modules and the channel on hand-made maps."""

import numpy as np
import pytest
import torch
from models_fixtures import poses_to_transforms, random_poses, tiny_config, two_frames

from models.channel import MessageChannel
from models.collaboration.base import CollabResult, pair_mask
from models.collaboration.cat import CatFusion
from models.collaboration.disconet import DiscoGraph
from models.collaboration.max import MaxFusion
from models.collaboration.mean import MeanFusion
from models.collaboration.sum import SumFusion
from models.collaboration.v2vnet import ConvGRUCell, V2VNetFusion
from models.collaboration.weighted_average import WeightedAverageFusion
from models.collaboration.when2com import SELF_PREFERENCE, When2comFusion
from models.compression import MessageCodec
from models.registry import build_model
from models.warping import affine_theta, feature_grid, warp_maps

MASK = torch.tensor([[1, 0, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=torch.bool)


def _maps(seed=0, b=2, a=5, c=8, s=6) -> torch.Tensor:
    maps = torch.rand(b, a, c, s, s, generator=torch.Generator().manual_seed(seed))
    return maps * MASK[:, :, None, None, None]


def _exchange_for(mask: torch.Tensor):
    def exchange(maps: torch.Tensor) -> torch.Tensor:
        """Pose-agnostic, uncompressed exchange: [b, i, j] = maps[b, j] where both present."""
        pm = pair_mask(mask)[:, :, :, None, None, None]
        return maps[:, None].expand(-1, maps.shape[1], -1, -1, -1, -1) * pm

    return exchange


_identity_exchange = _exchange_for(MASK)


def test_channel_puts_own_map_on_diagonal_and_warped_messages_elsewhere():
    cfg = tiny_config()
    rng = np.random.default_rng(3)
    transforms = poses_to_transforms(random_poses(rng, 2, 5))
    channel = MessageChannel(MessageCodec(8, 1, "float32"), cfg.grid, pose_aware=True, level=3)
    maps = _maps()
    out = channel.exchange(maps, MASK, transforms)
    assert out.shape == (2, 5, 5, 8, 6, 6)
    for b in range(2):
        for i in range(5):
            for j in range(5):
                if not (MASK[b, i] and MASK[b, j]):
                    assert out[b, i, j].abs().max() == 0
                elif i == j:
                    torch.testing.assert_close(out[b, i, j], maps[b, i])
                else:
                    theta = affine_theta(transforms[b, i, j][None], feature_grid(cfg.grid, 3))
                    torch.testing.assert_close(out[b, i, j], warp_maps(maps[b, j][None], theta)[0])


def test_float16_message_is_rounded():
    codec = MessageCodec(8, 1, "float16")
    x = torch.rand(2, 8, 3, 3) + 1.0
    sent = codec.encode(x)
    torch.testing.assert_close(sent, x.half().float())
    assert (sent != x).any()
    torch.testing.assert_close(codec(x), x.half().float())  # what the receiver gets, too


@pytest.mark.parametrize("ratio", [2, 4, 8])
def test_the_autoencoder_sends_channels_over_r_and_reconstructs_a_non_negative_map(ratio):
    """The bottleneck is Cc / r channels; the decoder ends in BN-ReLU (the reference code's
    decompressor), so what the receiver reconstructs is >= 0 like the map it stands for."""
    torch.manual_seed(0)
    codec = MessageCodec(32, ratio, "float32").train()
    x = torch.randn(3, 32, 4, 4)
    assert codec.encode(x).shape == (3, 32 // ratio, 4, 4)
    out = codec(x)
    assert out.shape == x.shape and out.min() >= 0 and out.max() > 0


def test_disconet_weights_sum_to_one_over_present_agents_and_zero_for_absent():
    graph = DiscoGraph(8).eval()
    maps = _maps()
    result = graph(maps, MASK, _identity_exchange)
    w = result.edge_weights  # [B, A, A, h, w]
    pm = pair_mask(MASK)
    assert (w >= 0).all()
    assert w[~pm].abs().max() == 0
    sums = w.sum(dim=2)  # over senders j
    torch.testing.assert_close(sums[MASK], torch.ones_like(sums[MASK]))
    assert sums[~MASK].abs().max() == 0
    # H_i = sum_j W_ij * F_j (identity exchange)
    expected = (w[:, :, :, None] * _identity_exchange(maps)).sum(2)
    torch.testing.assert_close(result.fused, expected)


def test_disconet_alone_agent_keeps_its_own_map():
    mask = torch.tensor([[True, False, False]])
    maps = torch.rand(1, 3, 8, 4, 4) * mask[:, :, None, None, None]
    result = DiscoGraph(8).eval()(maps, mask, _exchange_for(mask))
    torch.testing.assert_close(result.fused[0, 0], maps[0, 0])  # weight 1 on itself


@pytest.mark.parametrize("hidden", ["own", "zeros"])
def test_v2vnet_one_round_is_its_gru_on_own_and_neighbours_mean(hidden):
    """h_i <- GRU([F_i, mean_{j != i} F_j], state): state F_i (V2VNet's paper) or 0 (the
    reference code's `convgru(cat_feat, None)`); absent slots stay zero."""
    torch.manual_seed(0)
    fusion = V2VNetFusion(8, rounds=1, hidden=hidden).eval()
    maps = _maps()
    out = fusion(maps, MASK, _identity_exchange).fused
    others_mean = (maps[0, 2], maps[1, [0, 2, 3, 4]].mean(0))
    for (b, i), mean in zip([(0, 0), (1, 1)], others_mean, strict=True):
        state = maps[b, i] if hidden == "own" else torch.zeros_like(maps[b, i])
        x = torch.cat([maps[b, i], mean])[None]
        torch.testing.assert_close(out[b, i], fusion.gru(x, state[None])[0])
    assert out[0, 1].abs().max() == 0 and out[0, 3].abs().max() == 0


def test_v2vnet_without_its_own_state_forgets_the_own_map_scale():
    """With the reference code's zero state every round's output is z * tanh(.), inside
    (-1, 1) whatever the input; with the own state the gate keeps part of F_i (here ~10)."""
    torch.manual_seed(0)
    maps = _maps() * 10.0
    own = V2VNetFusion(8, rounds=3, hidden="own").eval()
    zeros = V2VNetFusion(8, rounds=3, hidden="zeros").eval()
    zeros.load_state_dict(own.state_dict())  # the same weights: only the state differs
    assert own(maps, MASK, _identity_exchange).fused.abs().max() > 2.0
    assert zeros(maps, MASK, _identity_exchange).fused.abs().max() < 1.0
    with pytest.raises(ValueError, match=r"v2v_hidden='none'; allowed: \('own', 'zeros'\)"):
        V2VNetFusion(8, rounds=3, hidden="none")


def test_mean_and_max_only_see_present_agents():
    maps = _maps()
    maps_garbage = maps.clone()
    maps_garbage[0, 1] = 1e3  # an absent slot holding garbage must not leak in
    mean = MeanFusion()(maps, MASK, _identity_exchange).fused
    torch.testing.assert_close(mean[0, 0], (maps[0, 0] + maps[0, 2]) / 2)
    torch.testing.assert_close(mean[1, 3], maps[1].mean(0))
    mx = MaxFusion()(maps_garbage, MASK, _identity_exchange).fused
    torch.testing.assert_close(mx[0, 2], torch.maximum(maps[0, 0], maps[0, 2]))
    assert mx[0, 1].abs().max() == 0


@pytest.mark.parametrize("selection", ["when2com", "who2com"])
def test_when2com_selection_in_eval(selection):
    fusion = When2comFusion(8, selection=selection, key_size=16, query_size=4, threshold=0.2)
    maps = _maps()
    fusion.train()
    soft = fusion(maps, MASK, _identity_exchange).attention
    torch.testing.assert_close(soft.sum(2)[MASK], torch.ones(int(MASK.sum())))
    fusion.eval()
    with torch.no_grad():
        soft_eval = fusion.attention(maps, MASK)
        hard = fusion(maps, MASK, _identity_exchange).attention
    eye = torch.eye(5, dtype=torch.bool)
    if selection == "who2com":
        assert ((hard > 0).sum(2)[MASK] == 1).all()  # exactly one source a present agent
        best = (soft_eval + SELF_PREFERENCE * eye).argmax(2)
        assert (hard.argmax(2)[MASK] == best[MASK]).all()
    else:  # the reference's activated_select: the ego's own weight thresholded like the rest
        preferred = soft_eval + SELF_PREFERENCE * eye
        torch.testing.assert_close(hard, preferred * (preferred > 0.2) * pair_mask(MASK))
    assert hard[~pair_mask(MASK)].abs().max() == 0


def test_when2com_drops_the_egos_own_map_where_its_weight_is_below_the_threshold():
    """The own map used to be kept whatever its weight; the reference thresholds it too."""
    fusion = When2comFusion(8, selection="when2com", key_size=16, query_size=4, threshold=0.2)
    mask = torch.ones(1, 3, dtype=torch.bool)
    attn = torch.tensor([[[0.1, 0.6, 0.3], [0.05, 0.9, 0.05], [0.3, 0.3, 0.4]]])
    kept = fusion.select(attn, mask)
    expected = torch.tensor([[[0.0, 0.6, 0.3], [0.0, 0.901, 0.0], [0.3, 0.3, 0.401]]])
    torch.testing.assert_close(kept, expected)


def test_who2com_agents_with_identical_maps_each_pick_their_own():
    # every score ties; without the reference's preference for the ego, all picked slot 0
    fusion = When2comFusion(8, selection="who2com", key_size=16, query_size=4, threshold=0.2)
    maps = _maps()[1:2, :1].expand(1, 5, -1, -1, -1).contiguous()
    mask = torch.ones(1, 5, dtype=torch.bool)
    fusion.eval()
    with torch.no_grad():
        hard = fusion(maps, mask, _exchange_for(mask)).attention
    np.testing.assert_array_equal(hard[0].argmax(1).numpy(), np.arange(5))


def test_pose_agnostic_methods_ignore_transforms():
    bev, mask, transforms = two_frames()
    for name, depends in [("when2com", False), ("when2com-pose-aware", True), ("disconet", True)]:
        model = build_model(name, config=tiny_config()).eval()
        with torch.no_grad():
            a = model(bev, mask, transforms).features["H"]
            b = model(bev, mask, torch.eye(4).expand_as(transforms)).features["H"]
        assert torch.equal(a, b) != depends, name


def _present(mask: torch.Tensor) -> list[tuple[int, int]]:
    return [tuple(ix) for ix in mask.nonzero().tolist()]


def test_disconet_edge_encoder_reads_the_receivers_own_map_then_the_message():
    """Π([F_i, F_{j->i}]) for every present pair (b, i, j), in that channel order."""
    graph = DiscoGraph(8).eval()
    maps = _maps()
    seen = []
    graph.edge_encoder.register_forward_pre_hook(lambda _m, args: seen.append(args[0]))
    graph(maps, MASK, _identity_exchange)
    received = _identity_exchange(maps)
    pairs = pair_mask(MASK).nonzero().tolist()
    expected = torch.stack([torch.cat([maps[b, i], received[b, i, j]]) for b, i, j in pairs])
    torch.testing.assert_close(seen[0], expected)


def test_sum_adds_every_present_agents_map_self_included():
    maps = _maps()
    fused = SumFusion()(maps, MASK, _identity_exchange).fused
    torch.testing.assert_close(fused[0, 0], maps[0, 0] + maps[0, 2])
    torch.testing.assert_close(fused[1, 3], maps[1].sum(0))
    assert fused[0, 1].abs().max() == 0


def test_max_of_negative_maps_ignores_the_zeros_of_absent_slots():
    """The built-in codecs end in a ReLU, but MaxFusion takes any maps (a plugin's may be
    negative): an absent slot's zero must not win the max."""
    maps = (_maps() - 2.0) * MASK[:, :, None, None, None]  # all present values in [-2, -1)
    mx = MaxFusion()(maps, MASK, _identity_exchange).fused
    torch.testing.assert_close(mx[0, 0], torch.maximum(maps[0, 0], maps[0, 2]))
    torch.testing.assert_close(mx[1, 4], maps[1].amax(0))
    assert mx[0, 1].abs().max() == 0


def test_cat_reduces_the_mean_of_the_others_beside_the_own_map():
    torch.manual_seed(0)
    fusion = CatFusion(8).eval()
    maps = _maps()
    fused = fusion(maps, MASK, _identity_exchange).fused
    for b, i in _present(MASK):
        others = [j for j in range(5) if MASK[b, j] and j != i]
        x = torch.cat([maps[b, others].mean(0), maps[b, i]])[None]
        torch.testing.assert_close(fused[b, i], fusion.reduce(x)[0])
    assert fused[~MASK].abs().max() == 0


def test_weighted_average_softmax_over_present_senders_and_its_sum():
    torch.manual_seed(0)
    fusion = WeightedAverageFusion(8, map_size=6).eval()
    maps = _maps()
    result = fusion(maps, MASK, _identity_exchange)
    w, pm = result.attention, pair_mask(MASK)
    assert w[~pm].abs().max() == 0 and (w[pm] > 0).all()
    torch.testing.assert_close(w.sum(2)[MASK], torch.ones(int(MASK.sum())))
    expected = (w[:, :, :, None, None, None] * _identity_exchange(maps)).sum(2)
    torch.testing.assert_close(result.fused, expected)
    torch.testing.assert_close(result.edge_weights, w[..., None, None].expand(2, 5, 5, 6, 6))


def test_v2vnet_rounds_chain_each_round_resends_the_last_hidden_map():
    """Round r + 1 exchanges and updates the maps round r made (ai4ce/DiscoNet's chaining)."""
    torch.manual_seed(0)
    fusion = V2VNetFusion(8, rounds=2, hidden="own").eval()
    maps = _maps()
    h = maps
    for _ in range(2):
        new_h = torch.zeros_like(h)
        for b, i in _present(MASK):
            others = [j for j in range(5) if MASK[b, j] and j != i]
            x = torch.cat([h[b, i], h[b, others].mean(0)])[None]
            new_h[b, i] = fusion.gru(x, h[b, i][None])[0]
        h = new_h
    torch.testing.assert_close(fusion(maps, MASK, _identity_exchange).fused, h)


def test_conv_gru_cell_is_the_gated_update_of_its_docstring():
    """h' = (1 - z) h + z tanh(W [x, r h]), (r, z) = sigmoid(W_g [x, h])."""
    torch.manual_seed(0)
    cell = ConvGRUCell(3, 2)
    x, h = torch.randn(1, 3, 5, 5), torch.randn(1, 2, 5, 5) * 3.0
    gates = torch.sigmoid(torch.nn.functional.conv2d(
        torch.cat([x, h], 1), cell.gates.weight, cell.gates.bias, padding=1
    ))  # fmt: skip
    r, z = gates[:, :2], gates[:, 2:]
    cand = torch.tanh(torch.nn.functional.conv2d(
        torch.cat([x, r * h], 1), cell.candidate.weight, cell.candidate.bias, padding=1
    ))  # fmt: skip
    torch.testing.assert_close(cell(x, h), (1 - z) * h + z * cand)


def test_when2com_scores_are_the_receivers_query_against_each_senders_key():
    """a_ij = softmax_j((W q_i) . k_j / sqrt(key_size)) over the present j."""
    torch.manual_seed(0)
    fusion = When2comFusion(8, selection="when2com", key_size=16, query_size=4, threshold=0.2)
    fusion.eval()
    maps = _maps()
    with torch.no_grad():
        attn = fusion.attention(maps, MASK)
        for b in range(2):
            present = MASK[b].nonzero()[:, 0]
            keys, queries = fusion.key_query(maps[b, present])
            scores = fusion.query_to_key(queries) @ keys.T / 4.0
            expected = torch.zeros(5, 5)
            expected[present[:, None], present[None]] = torch.softmax(scores, dim=1)
            torch.testing.assert_close(attn[b], expected)


def test_compressed_channel_leaves_the_own_map_on_the_diagonal_uncompressed():
    """Only what is sent goes through the autoencoder: i's own map reaches its fusion as it is."""
    torch.manual_seed(0)
    codec = MessageCodec(8, 2, "float32").eval()
    channel = MessageChannel(codec, tiny_config().grid, pose_aware=False, level=3)
    maps = _maps()
    with torch.no_grad():
        out = channel.exchange(maps, MASK, torch.eye(4).expand(2, 5, 5, 4, 4))
        decoded = codec(maps[1, 2][None])[0]
    torch.testing.assert_close(out[1, 3, 3], maps[1, 3])
    torch.testing.assert_close(out[0, 2, 2], maps[0, 2])
    torch.testing.assert_close(out[1, 0, 2], decoded)  # a partner's: encoded and decoded
    assert (out[1, 0, 2] - maps[1, 2]).abs().max() > 1e-3


def test_who2com_each_receiver_takes_the_one_sender_it_attends_to_most():
    """Row i of the attention is receiver i's over senders j: its argmax (the ego's own weight
    + SELF_PREFERENCE first) is the one map i uses; an absent slot is never taken or served."""
    fusion = When2comFusion(8, selection="who2com", key_size=16, query_size=4, threshold=0.2)
    mask = torch.tensor([[True, True, True, False]])
    attn = torch.tensor(
        [[[0.1, 0.6, 0.3, 0.0], [0.05, 0.9, 0.05, 0.0], [0.5, 0.2, 0.3, 0.0], [0.0] * 4]]
    )
    expected = torch.zeros(1, 4, 4)
    expected[0, 0, 1] = expected[0, 1, 1] = expected[0, 2, 0] = 1.0
    torch.testing.assert_close(fusion.select(attn, mask), expected)
    tie = torch.tensor([[[0.4996, 0.5004, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0], [0.0] * 4, [0.0] * 4]])
    picked = fusion.select(tie, torch.tensor([[True, True, False, False]])).argmax(2)[0, :2]
    assert picked.tolist() == [0, 1]  # within 0.001 of a partner the ego keeps its own map


class _Wrong(torch.nn.Module):
    """A plugin's collaboration module that returns `make(own, exchange)`."""

    def __init__(self, make) -> None:
        super().__init__()
        self.make = make

    def forward(self, own, agent_mask, exchange):
        return self.make(own, exchange)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda own, ex: own, r"_Wrong.forward returned a Tensor; return models.collaboration"),
        (lambda own, ex: (own, None), r"_Wrong.forward returned a tuple"),
        (
            lambda own, ex: CollabResult(fused=ex(own)),  # [B, A, A, ...] never reduced
            r"CollabResult.fused must be \[B, A, C, h, w\] = \(2, 5, 32, 4, 4\); got \(2, 5, 5,",
        ),
        (lambda own, ex: CollabResult(fused=own[:, :, :16]), r"got \(2, 5, 16, 4, 4\)"),
        (lambda own, ex: CollabResult(fused=own.double()), r"fused is torch.float64, the maps"),
        (  # a C/2 message through the channel: the bytes a frame counted C (a plugin audit)
            lambda own, ex: CollabResult(fused=ex(own[:, :, :16])[:, :, 0]),
            r"exchange\(\) sends \[B, A, C, h, w\] maps with C = 32, the message the bandwidth",
        ),
        (
            lambda own, ex: CollabResult(fused=own, edge_weights=torch.ones(3)),
            r"edge_weights must be \[B, A\(i\), A\(j\), h, w\] with B, A = 2, 5; got \(3,\)",
        ),
    ],
)
def test_a_collaboration_result_of_the_wrong_kind_names_its_module(make, message) -> None:
    """A plugin's mistake in what its module returns was a traceback from deep in the decoder
    ("'Tensor' object has no attribute 'fused'", "got 80 channels") or, for its edge weights,
    an error of the pictures after all the training (a plugin audit)."""
    model = build_model("disconet", config=tiny_config())
    model.collaboration = _Wrong(make)
    bev, mask, transforms = two_frames()
    with pytest.raises(ValueError, match=message):
        model(bev, mask, transforms)
    model.collaboration = _Wrong(lambda own, ex: CollabResult(fused=own))  # the right kind
    model(bev, mask, transforms)
