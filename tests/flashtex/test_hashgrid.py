import itertools

import pytest
import torch

import flashtex.texture.hashgrid
from flashtex.texture.hashgrid import _PRIMES, HashGridConfig, HashGridEncoding, HashGridField


def test_dense_level_is_exact_trilinear_interpolation():
    enc = HashGridEncoding(HashGridConfig(levels=1, log2_table_size=12, base_resolution=4))
    pts = torch.rand(40, 3) * 2 - 1
    out = enc(pts)
    table = enc.table.detach().reshape(5, 5, 5, 2)  # row = x + 5 (y + 5 z)
    x = (pts + 1) / 2 * 4
    for i in range(40):
        b = x[i].floor().clamp(max=3).long()
        f = x[i] - b
        want = torch.zeros(2)
        for dx, dy, dz in itertools.product((0, 1), (0, 1), (0, 1)):
            w = (f[0] if dx else 1 - f[0]) * (f[1] if dy else 1 - f[1]) * (f[2] if dz else 1 - f[2])
            want += w * table[b[2] + dz, b[1] + dy, b[0] + dx]
        torch.testing.assert_close(out[i], want, atol=1e-6, rtol=0)


def test_int32_hash_matches_the_int64_definition():
    c = torch.randint(0, 5000, (2000, 3))
    ref = ((c[:, 0] * 1) ^ (c[:, 1] * 2654435761) ^ (c[:, 2] * 805459861)) & ((1 << 19) - 1)
    c32 = c.int()
    got = ((c32[:, 0] * _PRIMES[0]) ^ (c32[:, 1] * _PRIMES[1]) ^ (c32[:, 2] * _PRIMES[2])) & ((1 << 19) - 1)
    assert torch.equal(ref, got.long())


def test_custom_backward_matches_autograd_gather():
    enc = HashGridEncoding(HashGridConfig(levels=6, log2_table_size=10, base_resolution=4)).double()
    pts = torch.rand(64, 3, dtype=torch.float64) * 2 - 1
    assert torch.autograd.gradcheck(
        lambda t: _with_table(enc, t, pts), (enc.table.detach().clone().requires_grad_(),)
    )


def _with_table(enc, table, pts):
    saved = enc.table
    enc.table = torch.nn.Parameter(table) if not isinstance(table, torch.nn.Parameter) else table
    try:
        corners = [
            enc._level_corners(((pts + 1) * 0.5).clamp(0, 1).float(), lvl) for lvl in range(enc.config.levels)
        ]
        return flashtex.texture.hashgrid._InterpolateLevels.apply(
            table, *(t for pair in corners for t in pair)
        )
    finally:
        enc.table = saved


def test_default_config_sizes_and_output_ranges():
    field = HashGridField()
    assert field.config.resolutions()[0] == 16 and field.config.resolutions()[-1] > 3000
    assert field.encoding.table.shape[0] < 16 * 2**19  # coarse levels take only what they need
    out = field(torch.rand(1000, 3) * 2 - 1)
    assert 0.03 <= out["albedo"].min() and out["albedo"].max() <= 0.8
    assert 0.08 <= out["roughness"].min() and out["roughness"].max() <= 0.9
    assert 0.0 <= out["metallic"].min() and out["metallic"].max() <= 0.9
    torch.testing.assert_close(out["normal"].norm(dim=1), torch.ones(1000))
    assert (out["normal"][:, 2] > 0.5).all()  # near-flat bump at init


def test_seeded_init_and_state_dict_round_trip(tmp_path):
    cfg = HashGridConfig(levels=4, log2_table_size=12, seed=7)
    a, b = HashGridField(cfg), HashGridField(cfg)
    p = torch.rand(100, 3) * 2 - 1
    torch.testing.assert_close(a(p)["albedo"], b(p)["albedo"], rtol=0, atol=0)
    assert not torch.equal(
        a(p)["albedo"], HashGridField(HashGridConfig(levels=4, log2_table_size=12, seed=8))(p)["albedo"]
    )
    torch.save(a.to_dict(), tmp_path / "field.pt")
    c = HashGridField.from_dict(torch.load(tmp_path / "field.pt"))
    for k, v in a(p).items():
        assert torch.equal(v, c(p)[k])


def test_bad_config():
    with pytest.raises(ValueError, match="levels must be in"):
        HashGridField(HashGridConfig(levels=0))
    with pytest.raises(ValueError, match="backend must be 'torch' or 'tcnn'"):
        HashGridField(backend="cuda")
