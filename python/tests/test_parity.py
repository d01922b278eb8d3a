"""Parity tests of ``nest_torch`` (pytest; skipped cleanly without torch).

- every shipped checkpoint loads strictly (``load_state_dict(strict=True)``, same keys);
- the package reproduces the golden files under ``tests/golden/`` (written by
  ``python/scripts/make_golden.py``), including the one-AdamW-step checkpoint;
- ``EtaKey`` reproduces draws printed by the Rust ``nest_hypergraph::EtaKey`` bit for bit;
- ``save`` → ``load`` round-trips tensors and metadata;
- the configuration's JSON and validation; every ablation and option builds and runs; the
  masking semantics (padded agents, fully masked queries, batch independence).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
np = pytest.importorskip("numpy")
safetensors_torch = pytest.importorskip("safetensors.torch")

import nest_torch  # noqa: E402
from nest_torch import NestConfig, NestModel  # noqa: E402
from nest_torch.batch import Batch  # noqa: E402
from nest_torch.config import Clustering, ConfigError, SizePrior  # noqa: E402
from nest_torch.eta import EtaKey, eta_matrix, fnv1a64  # noqa: E402
from nest_torch.layers import MultiHeadAttention  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
WEIGHTS = REPO / "weights"
GOLDEN = REPO / "tests" / "golden"
SHIPPED = sorted(WEIGHTS.glob("*.safetensors"))
#: Parameter counts of the shipped models (weights/README.md).
#: Parameter counts (as `cargo xtask inspect` prints them): the ETH/UCY folds with the target
#: readout, zara1 with the relative readout (its `relative.*` tensors), the highway model.
PARAMETERS = {"eth_ucy": 487_782, "eth_ucy_relative": 508_902, "highway.safetensors": 307_640}
DISCRETE = ("incidence", "shortcut", "eta")
INPUTS = ("agents", "agent_mask", "agent_valid", "agent_class", "lanes", "lane_valid",
          "future", "future_mask")

# Printed by a throwaway Rust program (nest_hypergraph::EtaKey, rand_chacha 0.9.0) outside the
# repository; each draw as the integer k with η = k / 2^24.
#: (seed, sample id, FNV-1a stream, EtaKey::from_name(seed, id).draws(n) · 2^24)
ETA_FROM_NAME: list[tuple[int, str, int, list[int]]] = [
    (
        0,
        'zara1/000123',
        9557859331933252009,
        [
            5133238, 13995380, 14138226, 7524607, 3061848, 3110166, 722236, 7707278, 10221118,
            9090943, 11876068, 4924768, 13685274, 178547, 15893191, 12684169, 3842238, 3819064,
            8705132, 1118893, 5319011, 11379932, 1639170, 13172025, 1125131, 3069036, 12006842,
            4702211, 8772311, 1725714, 215832, 10187514, 10386408, 9538250, 10893304, 12692658,
            5539854, 3001506, 8970023, 402814
        ],
    ),
    (
        7,
        '',
        14695981039346656037,
        [
            12195625, 6367583, 9824535, 8898713, 2701244, 9074478, 8945710, 2768507, 5602504,
            15312871, 1467931, 13193337, 2584516, 4949308, 8592142, 13409556, 5310007, 2822490,
            5891312, 15712511
        ],
    ),
    (
        0,
        'eth_ucy-zara1:crowds_zara01:t=120:agent=7',
        7236575459628382565,
        [
            14375119, 10679757, 598119, 9858284, 3445590, 3515860, 8256786, 1374505, 11409967,
            3565537, 11107672, 6449424, 12495808, 14826951, 14279633, 8651418, 8536032, 15541959,
            16300623, 9921556, 1055596, 9868132, 3404485, 6450309, 14991420, 2533295, 16236047,
            10547011, 3820821, 11512276, 6225826, 1182021, 14012080, 6464443, 15910584, 7025499,
            13527223, 10427754, 12580270, 15881621, 14936962, 10684902, 9341376, 11767837, 2806426,
            202703, 13475927, 13662987, 10659152, 12012471, 14827509, 4464043, 6255539, 5901460,
            13625858, 3065546, 4443161, 3080313, 4901095, 9145657, 15675469, 10422337, 15536968,
            7813536, 4677690, 219632, 7081191, 7381235, 9629125, 13730820, 3778351, 16141331,
            11172960, 3851533, 8420652, 1059612, 13771344, 5541671, 11983201, 4495466, 7881782,
            16052779, 1700151, 10697159, 14543415, 6306793, 5924693, 15251529, 7745269, 11191071,
            1161858, 11469744, 12068761, 5788949, 2121163, 2772458, 11122983, 150728, 2228346,
            12049590, 6162673, 1664835, 8344233, 4737881, 545760, 7982029, 2747306, 10414077,
            15455578, 16022755, 9878159, 2632319, 14651014, 2469556, 9742556, 7239975, 16078380,
            12449279, 5750543, 1982076, 16410740, 6627100, 7142978, 14233674, 6728864, 496800,
            8793019, 6527418, 6571068, 14932772
        ],
    ),
    (
        18446744073709551615,
        'highd/01/42',
        14174261801243384298,
        [
            4526298, 12502029, 3413305, 15554823, 6582297, 10665642, 7020550, 2376831, 4059914,
            2000106, 2039093, 12171050, 1381801, 4438490, 13455390, 7217788, 16236141
        ],
    ),
    (
        12345678901234,
        'tok',
        6267241675612331965,
        [
            3071645, 8403988, 1177207, 9723889, 3941417, 13735278, 12621834, 9542151, 4143050,
            9666556, 310418, 7854831, 10287470, 6740846, 15837421, 4833292, 11247911, 16186083,
            5068923, 982471, 12725833, 2727079, 14579923, 11357089, 16224260, 10636630, 9536823,
            6837925, 680958, 3411599, 4042881, 12730869, 7316379, 629364, 7405794, 13439883,
            15399132, 13007797, 7363953, 12507534, 7330735, 11705153, 9219638, 2124708, 7969656,
            11289029, 8224295, 4206044, 5253674, 13328490, 13715011, 7778789, 9888592, 6080982,
            1225082, 15722105, 15535374, 7140017, 3766810, 541642, 5432583, 14218248, 10569204,
            13643752, 15975346, 5465553, 15463345, 4919763, 14245075, 13623254
        ],
    ),
]
#: (seed, stream, index, EtaKey::new(seed, stream).eta(index) · 2^24)
ETA_AT: list[tuple[int, int, int, int]] = [
    (3, 5, 0, 2739592),
    (3, 5, 15, 14797334),
    (3, 5, 16, 1755622),
    (3, 5, 63, 10841664),
    (3, 5, 64, 1081321),
    (3, 5, 1000003, 7175260),
    (1, 18446744073709551615, 77, 216359),
]


# ------------------------------------------------------------------ Rust reference values
# Printed by a throwaway Rust program outside the repository (nest_model at commit 0b7d290 for
# eth, hotel, univ and zara2, fc018b7 for zara1 (its relative-readout checkpoint of the
# eleventh session) and 823965c for the highway models: `Checkpoint::read` +
# `NestModel::forward(batch, Sampling::Eval { seed: 0 })`, and `NestModel::loss` + `backward`
# under the same sampling) on the full 8-sample batch files.
#: (checkpoint stem, batch stem, checksums of the Rust outputs)
RUST_OUTPUTS: list[tuple[str, str, dict]] = [
    (
        'eth_ucy-eth',
        'eth_ucy-eth-test',
        {'loc_sum': 5810.555501687094,
         'loc_abs_sum': 6424.4949694994075,
         'scale_sum': 709.6999563323334,
         'logits_sum': -38.09751782566309,
         'best': [10, 5, 5, 10, 10, 5, 10, 10],
         'fa_abs_sum': 2444.1147004489903,
         'entries': 294,
         'shortcuts': 21,
         'alpha_sum': 85.76169499754906,
         'clustering_sum': 517.1470819413662},
    ),
    (
        'eth_ucy-hotel',
        'eth_ucy-zara1-test',
        {'loc_sum': 4584.168560585,
         'loc_abs_sum': 5294.898727669577,
         'scale_sum': 795.9751607626677,
         'logits_sum': -56.876961067318916,
         'best': [16, 16, 16, 16, 16, 16, 16, 16],
         'fa_abs_sum': 1978.9290401354228,
         'entries': 219,
         'shortcuts': 5,
         'alpha_sum': 80.01536244153976,
         'clustering_sum': 442.2377195954323},
    ),
    (
        'eth_ucy-univ',
        'eth_ucy-eth-test',
        {'loc_sum': 5780.928850209208,
         'loc_abs_sum': 6566.754630411751,
         'scale_sum': 773.9760034577921,
         'logits_sum': -197.02172049880028,
         'best': [14, 14, 14, 14, 14, 14, 14, 14],
         'fa_abs_sum': 3805.6372918557026,
         'entries': 289,
         'shortcuts': 18,
         'alpha_sum': 76.49716055393219,
         'clustering_sum': 477.6128728687763},
    ),
    (
        'eth_ucy-zara1',
        'eth_ucy-zara1-test',
        {'loc_sum': 4560.846680994368,
         'loc_abs_sum': 5241.231936670473,
         'scale_sum': 756.3943525459617,
         'logits_sum': -59.368458468467,
         'best': [6, 9, 6, 6, 6, 6, 9, 6],
         'fa_abs_sum': 2294.6956410796556,
         'entries': 255,
         'shortcuts': 5,
         'alpha_sum': 50.11916055218899,
         'clustering_sum': 358.5674630254507},
    ),
    (
        'eth_ucy-zara2',
        'eth_ucy-zara1-test',
        {'loc_sum': 4613.512673184085,
         'loc_abs_sum': 5243.685210151174,
         'scale_sum': 784.9793817037717,
         'logits_sum': -26.091964479535818,
         'best': [9, 9, 9, 9, 9, 9, 9, 9],
         'fa_abs_sum': 1766.5113745417912,
         'entries': 236,
         'shortcuts': 7,
         'alpha_sum': 67.17645435035229,
         'clustering_sum': 454.3044788837433},
    ),
    (
        'highway',
        'highway-test',
        {'loc_sum': 77591.14554413423,
         'loc_abs_sum': 77619.0256784643,
         'scale_sum': 302.9416167130694,
         'logits_sum': -51.5307511985302,
         'best': [4, 4, 4, 4, 4, 0, 4, 4],
         'fa_abs_sum': 4036.6151550820796,
         'entries': 301,
         'shortcuts': 6,
         'alpha_sum': 13.998130890739125,
         'clustering_sum': 139.9445948112654},
    ),
    (
        'highway-ablation-A',
        'highway-test',
        {'loc_sum': 77808.48223007967,
         'loc_abs_sum': 77884.86029679886,
         'scale_sum': 446.6796256704256,
         'logits_sum': -34.828181363642216,
         'best': [0, 0, 0, 0, 5, 5, 5, 0],
         'fa_abs_sum': 4161.0502984569175,
         'entries': 175,
         'shortcuts': 51,
         'alpha_sum': 56.0,
         'clustering_sum': 123.96974234696614},
    ),
    (
        'highway-ablation-B',
        'highway-test',
        {'loc_sum': 77827.34383132673,
         'loc_abs_sum': 77925.19527608412,
         'scale_sum': 492.6166341174394,
         'logits_sum': -45.522786159068346,
         'best': [5, 5, 4, 5, 5, 5, 4, 5],
         'fa_abs_sum': 4027.897631856671,
         'entries': 121,
         'shortcuts': 0,
         'alpha_sum': 56.0,
         'clustering_sum': 123.93417927737092},
    ),
    (
        'highway-ablation-C',
        'highway-test',
        {'loc_sum': 77327.91899623092,
         'loc_abs_sum': 77726.64073100984,
         'scale_sum': 449.1876075556502,
         'logits_sum': -65.5504829287529,
         'best': [2, 2, 2, 2, 2, 2, 2, 2],
         'fa_abs_sum': 4129.499059859096},
    ),
]
#: (checkpoint stem, Rust loss total, size prior, L2 norms of some gradients)
RUST_GRADIENTS: list[tuple[str, float, float, dict[str, float]]] = [
    (
        'eth_ucy-zara1',
        1.8416075706481934,
        0.06449062377214432,
        {'agent_encoder.input_proj.weight': 0.12245538776703192,
         'predictor.generators.0.head.weight': 6.594327904593795,
         'forming.pi_alpha.0.weight': 0.29451667536688214,
         'forming.pi_beta.0.weight': 0.00012333269785567893,
         'forming.w_c.weight': 0.06894267472427264,
         'pooling.layers.0.lambda.0.weight': 0.00014015071071295788,
         'pooling.layers.1.vertex.0.weight': 0.09473455118883543,
         'relative.attn.in_proj_weight': 0.7742392590321188,
         'relative.geometry.0.weight': 0.044843997523385956},
    ),
    (
        'highway',
        -3.7534687519073486,
        0.13216115534305573,
        {'agent_encoder.input_proj.weight': 94.22855815403675,
         'predictor.generators.0.head.weight': 11.640237138715033,
         'forming.pi_alpha.0.weight': 0.5680303953124534,
         'forming.pi_beta.0.weight': 4.577892180247208e-05,
         'forming.w_c.weight': 0.0039275308474071725,
         'pooling.layers.0.lambda.0.weight': 0.011354092924579732,
         'pooling.layers.1.vertex.0.weight': 1.514506993917849,
         'lane_encoder.layers.0.linear.weight': 0.35278508749982007,
         'relative.attn.in_proj_weight': 6.398518102010613,
         'relative.geometry.0.weight': 1.040437490468354},
    ),
    (
        'highway-ablation-A',
        -3.6832122802734375,
        0.4935745596885681,
        {'agent_encoder.input_proj.weight': 103.40700798537983,
         'predictor.generators.0.head.weight': 33.28840594123277,
         'forming.w_c.weight': 0.060201987590530484,
         'pooling.layers.0.lambda.0.weight': 0.00674651473895851,
         'pooling.layers.1.vertex.0.weight': 1.1624647678904514,
         'lane_encoder.layers.0.linear.weight': 2.179341082350084,
         'relative.geometry.0.weight': 0.3932742326006444},
    ),
    (
        'highway-ablation-C',
        -3.7916030883789062,
        0.0,
        {'agent_encoder.input_proj.weight': 105.49635604597226,
         'predictor.generators.0.head.weight': 4.749338052894156,
         'pairwise.layers.0.attn.in_proj_weight': 0.8704976297084156,
         'lane_encoder.layers.0.linear.weight': 0.5504479660635805},
    ),
]


# ------------------------------------------------------------------------------ helpers
def golden_files() -> list[Path]:
    return sorted(p for p in GOLDEN.glob("*.safetensors") if p.name != "torch-step.safetensors")


def read_golden(path: Path) -> tuple[dict, dict]:
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, dict(f.metadata())


def batch_from_golden(tensors: dict, meta: dict) -> Batch:
    return Batch(
        agents=tensors["agents"],
        agent_mask=tensors["agent_mask"],
        agent_valid=tensors["agent_valid"],
        agent_class=tensors["agent_class"],
        future=tensors["future"],
        future_mask=tensors["future_mask"],
        lanes=tensors.get("lanes"),
        lane_valid=tensors.get("lane_valid"),
        sample_ids=json.loads(meta["sample_ids"]),
        dt=float(meta["dt"]),
    )


def assert_outputs_match(out: nest_torch.NestOutput, golden: dict, tol: float = 2e-5) -> None:
    names = [k for k in nest_torch.NestOutput.FIELDS if k in golden]
    assert set(out.tensors()) == set(names), (sorted(out.tensors()), names)
    for name in names:
        got, want = out.tensors()[name].float(), golden[name].float()
        assert got.shape == want.shape, name
        if name in DISCRETE:
            assert torch.equal(got, want), name
        else:
            err = (got - want).abs().max().item()
            scale = max(1.0, want.abs().max().item())
            assert err <= tol * scale, f"{name}: max |Δ| = {err}"


def fake_batch(cfg: NestConfig, b: int = 3, n: int = 5, lanes: int = 0, seed: int = 0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    valid = torch.zeros(b, n)
    for i in range(b):
        valid[i, : max(1, n - i)] = 1.0
    mask = (torch.rand(b, n, cfg.t_h, generator=g) > 0.2).float() * valid.unsqueeze(2)
    mask[:, 0, -1] = 1.0
    agents = torch.randn(b, n, cfg.t_h, 8, generator=g) * mask.unsqueeze(3)
    cls = torch.randint(0, 4, (b, n), generator=g) * valid.long()
    batch = Batch(
        agents=agents,
        agent_mask=mask,
        agent_valid=valid,
        agent_class=cls,
        future=torch.randn(b, cfg.t_f, 2, generator=g),
        future_mask=torch.ones(b, cfg.t_f),
        sample_ids=[f"fake/{seed}/{i}" for i in range(b)],
        dt=0.4,
    )
    if lanes:
        batch.lanes = torch.randn(b, lanes, cfg.lane_points, 4, generator=g)
        batch.lane_valid = torch.ones(b, lanes)
        batch.lane_valid[-1] = 0.0
    return batch


# ------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_checkpoint_loads_strictly(path: Path) -> None:
    model = nest_torch.load(path)
    _, tensors, meta = nest_torch.io.read_checkpoint(path)
    assert set(model.state_dict()) == set(tensors)
    for key, value in model.state_dict().items():
        assert torch.equal(value, tensors[key].float()), key
    if meta["format_version"] == "1":
        assert NestConfig.from_v1_json(meta["config"]) == model.config
    else:
        # Format 2 (checkpoints written since issue 29: argoverse1, the central-mode folds).
        assert meta["format_version"] == "2"
        assert NestConfig.from_json(meta["config"]) == model.config
    count = sum(p.numel() for p in model.parameters())
    if path.name.startswith("eth_ucy"):
        relative = model.config.readout == "target_relative"
        assert count == PARAMETERS["eth_ucy_relative" if relative else "eth_ucy"]
    if path.name == "highway.safetensors":
        assert count == PARAMETERS["highway.safetensors"]
    model.load_state_dict({k: v.float() for k, v in tensors.items()}, strict=True)


def test_mismatched_checkpoint_is_rejected(tmp_path: Path) -> None:
    model = nest_torch.load(WEIGHTS / "highway.safetensors")
    state = {k: v.contiguous() for k, v in model.state_dict().items()}
    del state["forming.w_c.weight"]
    state["extra.weight"] = torch.zeros(2)
    bad = tmp_path / "bad.safetensors"
    safetensors_torch.save_file(
        state, str(bad), metadata={"format_version": "2", "config": model.config.to_json()}
    )
    with pytest.raises(nest_torch.CheckpointError, match="1 missing.*1 unexpected"):
        nest_torch.load(bad)
    safetensors_torch.save_file(state, str(bad), metadata={"format_version": "3"})
    with pytest.raises(nest_torch.CheckpointError, match="format_version"):
        nest_torch.load(bad)


# ------------------------------------------------------------------------------ golden
@pytest.mark.parametrize("path", golden_files(), ids=lambda p: p.name)
def test_golden_outputs(path: Path) -> None:
    tensors, meta = read_golden(path)
    model = nest_torch.load(REPO / meta["checkpoint"])
    batch = batch_from_golden(tensors, meta)
    out = model.predict(batch, seed=int(meta["eval_seed"]))
    assert_outputs_match(out, tensors)
    # The inputs are the batch file's first samples.
    source = nest_torch.load_batch(REPO / meta["batch"])
    assert source.sample_ids[: len(batch)] == batch.sample_ids
    for name in INPUTS:
        if name in tensors:
            assert torch.equal(getattr(source, name)[: len(batch)], tensors[name]), name


def test_torch_step_golden_is_reproduced(tmp_path: Path) -> None:
    """One AdamW step from the zara1 checkpoint reproduces ``torch-step.safetensors``."""
    step = GOLDEN / "torch-step.safetensors"
    if not step.exists():
        pytest.skip("no torch-step golden")
    stepped = nest_torch.load(step)
    meta = stepped.metadata  # type: ignore[attr-defined]
    assert meta["format_version"] == "1" and meta["run.steps"] == "1"
    from nest_torch.bench_worker import make_optimizer, train_step

    torch.manual_seed(int(meta["run.step_seed"]))
    model = nest_torch.load(REPO / meta["run.source"])
    full = nest_torch.load_batch(REPO / meta["run.batch"])
    outputs, out_meta = read_golden(GOLDEN / "torch-step-outputs.safetensors")
    batch = full.select(list(range(len(json.loads(out_meta["sample_ids"])))))
    info = train_step(
        model,
        make_optimizer(model),
        batch,
        torch.Generator().manual_seed(int(meta["run.step_seed"])),
    )
    assert abs(info["loss"] - float(meta["run.loss"])) < 1e-4
    # Adam's first step is about lr · sign(g): an entry whose gradient is at rounding level
    # may move by up to 2 lr on another machine or thread count; nearly all agree to 1e-6.
    source = nest_torch.load(REPO / meta["run.source"]).state_dict()
    changed = 0
    total = close = 0
    for key, value in stepped.state_dict().items():
        diff = (model.state_dict()[key] - value).abs()
        assert diff.max().item() <= 2.5e-3, key
        total += diff.numel()
        close += int((diff <= 1e-6).sum())
        changed += int(not torch.equal(value, source[key]))
    assert close >= 0.999 * total, f"{total - close} of {total} entries differ by > 1e-6"
    assert changed > 0.9 * len(source)  # the step moved (almost) every tensor
    out = stepped.predict(batch_from_golden(outputs, out_meta))
    assert_outputs_match(out, outputs)


# --------------------------------------------------------------------------------- eta
@pytest.mark.parametrize("case", ETA_FROM_NAME, ids=lambda c: repr(c[1]))
def test_eta_from_name_matches_rust(case: tuple[int, str, int, list[int]]) -> None:
    seed, name, stream, words = case
    key = EtaKey.from_name(seed, name)
    assert key.stream == stream == fnv1a64(name)
    draws = key.draws(len(words))
    assert draws.dtype == np.float32
    assert (draws * np.float32(16777216.0)).astype(np.int64).tolist() == words
    assert np.all((draws > 0) & (draws <= 1))


@pytest.mark.parametrize("case", ETA_AT, ids=lambda c: f"{c[1]}@{c[2]}")
def test_eta_random_access_matches_rust(case: tuple[int, int, int, int]) -> None:
    seed, stream, index, word = case
    assert EtaKey(seed, stream).eta(index) * 16777216.0 == word
    # Random access agrees with a sequential fill from an earlier position.
    start = max(0, index - 20)
    assert EtaKey(seed, stream).fill(start, index - start + 1)[-1] * 16777216.0 == word


def test_eta_matrix_is_per_sample_draws() -> None:
    ids = [c[1] for c in ETA_FROM_NAME if c[0] == 0]
    m = eta_matrix(0, ids, 4, 5)
    for i, name in enumerate(ids):
        assert np.array_equal(m[i].reshape(-1), EtaKey.from_name(0, name).draws(20))


# ----------------------------------------------------------------------- save and load
def test_save_load_round_trip(tmp_path: Path) -> None:
    model = nest_torch.load(WEIGHTS / "highway-ablation-C.safetensors")
    path = tmp_path / "copy.safetensors"
    nest_torch.save(model, path, run_info={"seed": "3", "run.command": "pytest", "epochs": 2})
    again = nest_torch.load(path)
    assert again.config == model.config
    for key, value in model.state_dict().items():
        assert torch.equal(value, again.state_dict()[key]), key
    meta = again.metadata  # type: ignore[attr-defined]
    assert meta["format_version"] == "2"
    assert meta["run.seed"] == "3" and meta["run.command"] == "pytest" and meta["run.epochs"] == "2"
    assert json.loads(meta["config"]) == model.config.to_dict()
    assert not path.with_name(path.name + ".tmp").exists()


def test_batch_file_round_trip(tmp_path: Path) -> None:
    batch = nest_torch.load_batch(REPO / "tests/golden/batches/highway-test.safetensors")
    path = tmp_path / "b.safetensors"
    nest_torch.save_batch(batch, path)
    again = nest_torch.load_batch(path)
    assert again.sample_ids == batch.sample_ids and again.dt == batch.dt
    assert again.agent_ids == batch.agent_ids and again.frames == batch.frames
    for name, t in batch.tensors().items():
        assert torch.equal(t, getattr(again, name)), name


# ------------------------------------------------------------------------------ config
def test_config_json_round_trip_and_defaults() -> None:
    cfg = NestConfig.eth_ucy()
    assert NestConfig.from_json(cfg.to_json()) == cfg
    assert NestConfig.from_json(cfg.to_json(pretty=True)) == cfg
    assert NestConfig.from_json("{}") == NestConfig()
    assert NestConfig.from_json(NestConfig().to_json()) == NestConfig()
    # The Rust field order and JSON of the folded variants (`nest_model::NestConfig`).
    data = NestConfig.eth_ucy().to_dict()
    assert data["clustering"] == {"anchored": {"sigma": 10.0}}
    assert data["size_prior"] == {"weight": 1.0, "target": {"members": 3.0}}
    order = list(data)
    assert order.index("cv_prior") + 1 == order.index("clustering")
    assert order[-6:] == ["ablation", "alpha_slope_floor", "mode_target", "central_mode_weight",
                          "central_mode_mass", "kinematics"]
    for kinematics in ["recorded", "differenced", {"smoothed": {"window_s": 1.0}}]:
        cfg = NestConfig(kinematics=kinematics)
        assert NestConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ConfigError, match="kinematics"):
        NestConfig(kinematics="filtered").validate()
    cosine = NestConfig(clustering=Clustering("prototypes", sigma=None, score="cosine",
                                              temperature=0.25), size_prior=None)
    back = json.loads(cosine.to_json())
    assert back["clustering"] == {"prototypes": {"score": {"cosine": {"temperature": 0.25}}}}
    assert back["size_prior"] is None and NestConfig.from_dict(back) == cosine


def test_format_1_configs_fold_as_in_rust() -> None:
    # Every shipped checkpoint is of format 1: its flat configuration folds into the presets.
    for name, preset in [("eth_ucy-eth", NestConfig.eth_ucy()),
                         ("highway", NestConfig.highway())]:
        meta = nest_torch.io.read_checkpoint(WEIGHTS / f"{name}.safetensors")[2]
        assert "clustering_score" in json.loads(meta["config"])
        assert NestConfig.from_v1_json(meta["config"]) == preset, name
        with pytest.raises(ConfigError, match="format 1"):
            NestConfig.from_json(meta["config"])
    zara1 = nest_torch.io.read_checkpoint(WEIGHTS / "eth_ucy-zara1.safetensors")[2]
    assert NestConfig.from_v1_json(zara1["config"]).clustering == Clustering("anchored", sigma=5.0)
    # The cases of crates/nest-model/tests/config.rs.
    plain = NestConfig.from_v1_json("{}")
    assert plain.clustering == Clustering("prototypes", sigma=None, score="sigmoid_dot")
    assert plain.size_prior is None and plain.readout == "mean" and plain.beta_max == 1.0
    cosine = NestConfig.from_v1_json('{"clustering_score": "cosine", "anchor_sigma": 5.0, '
                                     '"size_prior_weight": 2.0, "size_prior_density": 0.4}')
    assert cosine.clustering == Clustering("prototypes", sigma=None, score="cosine",
                                           temperature=0.25)
    assert cosine.size_prior == SizePrior(2.0, members=None, fraction=0.4)
    for removed in ("input_scale", "wta_capacity", "counterfactual_weight",
                    "counterfactual_margin", "co_member_gradient", "overlap_prior_weight"):
        value = "[1, 1, 1, 1, 1, 1, 1, 1]" if removed == "input_scale" else "true" \
            if removed == "co_member_gradient" else "1.0"
        with pytest.raises(ConfigError, match="4cad1b4") as err:
            NestConfig.from_v1_json(f'{{"{removed}": {value}}}')
        assert err.value.field == removed
    assert NestConfig.from_v1_json('{"co_member_gradient": false}') == plain


def test_presets_equal_the_settings_files_of_the_shipped_checkpoints() -> None:
    # The twin's presets are the Rust presets: the settings the shipped models were trained with.
    for preset, name in [(NestConfig.eth_ucy(), "eth_ucy-groups.json"),
                         (NestConfig.highway(), "highway-groups.json")]:
        assert preset == NestConfig.from_json((WEIGHTS / name).read_text()), name
    # zara1's own file: the ETH/UCY preset with the anchored kernel's sigma at 5 m and the
    # relative readout; no other fold has one.
    zara1 = NestConfig.from_json((WEIGHTS / "eth_ucy-zara1.json").read_text())
    assert zara1 == dataclasses.replace(NestConfig.eth_ucy(),
                                        clustering=Clustering("anchored", sigma=5.0),
                                        readout="target_relative")
    for fold in ("eth", "hotel", "univ", "zara2"):
        assert not (WEIGHTS / f"eth_ucy-{fold}.json").exists(), fold
    assert NestConfig.eth_ucy().clustering == Clustering("anchored", sigma=10.0)
    assert NestConfig.eth_ucy().readout == "target"
    for preset in [NestConfig.eth_ucy(), NestConfig.nuscenes(), NestConfig.highway(),
                   NestConfig.argoverse1(), NestConfig.argoverse2()]:
        assert preset.validate() == preset


@pytest.mark.parametrize(
    "text, field",
    [
        ('{"hidden": 63}', "hidden"),
        ('{"heads": 3}', "heads"),
        ('{"modes": 0}', "modes"),
        ('{"tau": 0}', "tau"),
        ('{"beta_max": 0}', "beta_max"),
        ('{"beta_min": 1.0}', "beta_min"),
        ('{"wta_epsilon": 1.0}', "wta_epsilon"),
        ('{"max_agents": 0}', "max_agents"),
        ('{"fixed_beta": 2}', "fixed_beta"),
        ('{"size_prior": {"weight": 1, "target": {"members": -1}}}', "size_prior"),
        ('{"size_prior": {"weight": 0, "target": {"members": 3}}}', "size_prior"),
        ('{"size_prior": {"weight": 1, "target": {"fraction": 1.5}}}', "size_prior"),
        ('{"size_prior": {"weight": 1, "target": {"share": 0.5}}}', "json"),
        ('{"clustering": {"anchored": {"sigma": 0}}}', "clustering"),
        ('{"clustering": {"anchored": {"sigma": 5, "score": "cosine"}}}', "json"),
        ('{"clustering": {"prototypes": {"score": {"cosine": {"temperature": -1}}}}}',
         "clustering"),
        ('{"clustering": "anchored"}', "json"),
        ('{"alpha_slope_floor": 0.3}', "alpha_slope_floor"),
        ('{"wta_capacity": 0.5}', "json"),
        ('{"clustering_score": "cosine"}', "json"),
        ('{"bogus": 1}', "json"),
        ('{"readout": "max"}', "json"),
        ('{"hidden": 6.5}', "json"),
    ],
)
def test_config_validation(text: str, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        NestConfig.from_json(text)
    assert err.value.field == field


# ----------------------------------------------------------------- options and ablations
VARIANTS = [
    {"ablation": a} for a in nest_torch.config.ABLATIONS
] + [
    {"clustering": Clustering("anchored", sigma=10.0)},
    {"clustering": Clustering("anchored", sigma=5.0), "alpha_context": "ranked"},
    {"clustering": Clustering("prototypes", sigma=None, score="sigmoid_dot")},
    {"clustering": Clustering("prototypes", sigma=None, score="cosine", temperature=0.25)},
    {"clustering": Clustering("prototypes", sigma=None, score="centred_cosine",
                              temperature=0.25), "alpha_context": "scene"},
    {"clustering": Clustering("prototypes", sigma=None, score="centred_cosine",
                              temperature=0.25), "alpha_context": "ranked"},
    {"beta_max": 0.05},
    {"beta_max": 0.05, "beta_min": 0.01},
    {"readout": "target", "vertex_update": "residual"},
    {"decoder": "kinematic", "cv_prior": False},
    {"wta_epsilon": 0.1, "size_prior": SizePrior(1.0, members=3.0, fraction=None)},
    {"size_prior": SizePrior(0.5, members=None, fraction=0.3)},
    {"size_prior": None},
]


@pytest.mark.parametrize(
    "changes", VARIANTS, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items())
)
def test_every_variant_runs_and_trains(changes: dict) -> None:
    torch.manual_seed(0)
    # On format 1's defaults (the pre-groups model), so that each variant changes one thing.
    cfg = NestConfig.from_v1_dict(dict(hidden=16, heads=2, ffn_hidden=32, hyperedges=4, modes=3,
                                       t_h=4, t_f=5, lane_points=6)).replace(**changes)
    model = NestModel(cfg)
    batch = fake_batch(cfg, lanes=2)
    out = model.predict(batch)
    k = cfg.predictor_modes()
    assert out.loc.shape == out.scale.shape == (3, k, cfg.t_f, 2)
    assert out.probs.shape == (3, k) and torch.allclose(out.probs.sum(1), torch.ones(3))
    assert torch.isfinite(out.loc).all() and (out.scale >= cfg.min_scale).all()
    assert (out.fa[batch.agent_valid == 0] == 0).all()
    if cfg.uses_hypergraph():
        assert out.clustering is not None and out.incidence is not None
        valid = batch.agent_valid.unsqueeze(2)
        assert (out.incidence * (1 - valid) == 0).all()
        assert (out.shortcut <= out.incidence).all()
        assert (out.eta is None) == (not cfg.uses_small_world())
    else:
        assert out.clustering is None and out.incidence is None
    if not cfg.uses_context_fusion():
        assert torch.equal(out.context, out.interaction)
    model.train()
    _, parts = nest_torch.model_loss(model, batch, generator=torch.Generator().manual_seed(1))
    assert torch.isfinite(parts.total)
    parts.total.backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)


def test_attention_masking_semantics() -> None:
    torch.manual_seed(0)
    attn = MultiHeadAttention(8, 2)
    torch.nn.init.normal_(attn.in_proj_bias)
    torch.nn.init.normal_(attn.out_proj.bias)
    q, kv = torch.randn(2, 3, 8), torch.randn(2, 4, 8)
    valid = torch.tensor([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    out, w = attn.forward_with_weights(q, kv, kv, valid)
    assert torch.equal(out[1], torch.zeros(3, 8))  # fully masked: exactly zero, no bias
    assert torch.equal(w[0, :, :, 2:], torch.zeros(2, 3, 2))  # masked keys: exactly zero
    # The masked keys' values do not matter.
    kv2 = kv.clone()
    kv2[0, 2:] = 1e3
    fast = attn(q, kv, kv, valid)
    assert torch.equal(attn(q, kv2, kv2, valid)[0], fast[0])
    # The fused (scaled_dot_product_attention) path equals the explicit one.
    assert torch.equal(fast[1], torch.zeros(3, 8))
    assert torch.allclose(fast, out, atol=1e-6)
    # Without padding the layer equals torch.nn.MultiheadAttention with the same weights.
    ref = torch.nn.MultiheadAttention(8, 2, batch_first=True)
    ref.load_state_dict(attn.state_dict())
    want, _ = ref(q, kv, kv, need_weights=False)
    assert torch.allclose(attn(q, kv, kv, torch.ones(2, 4)), want, atol=1e-6)


def test_eval_is_independent_of_batching_and_padding() -> None:
    model = nest_torch.load(WEIGHTS / "eth_ucy-zara1.safetensors")
    full = nest_torch.load_batch(REPO / "tests/golden/batches/eth_ucy-zara1-test.safetensors")
    together = model.predict(full)
    alone = model.predict(full.select([5]))
    for name in ("loc", "scale", "probs", "fa", "clustering", "alpha"):
        got = getattr(alone, name)[0]
        want = getattr(together, name)[5]
        assert torch.allclose(got, want, atol=1e-5), name
    assert torch.equal(alone.incidence[0], together.incidence[5])
    # Trimming the padded width: n real agents of sample 0, padding removed.
    n = int(full.agent_valid[0].sum())
    trimmed = full.select([0])
    for name in ("agents", "agent_mask", "agent_valid", "agent_class"):
        setattr(trimmed, name, getattr(trimmed, name)[:, :n])
    small = model.predict(trimmed)
    assert torch.allclose(small.loc[0], together.loc[0], atol=1e-5)
    assert torch.equal(small.incidence[0], together.incidence[0, :n])


def test_readme_example_runs(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import re

    text = (REPO / "python" / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)  # type: ignore[union-attr]
    assert len(code.strip().splitlines()) <= 10
    monkeypatch.chdir(REPO)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 8 and all(": mode " in line for line in printed)


@pytest.mark.parametrize("case", RUST_OUTPUTS, ids=lambda c: c[0])
def test_outputs_match_rust_reference(case: tuple[str, str, dict]) -> None:
    stem, batch_stem, want = case
    model = nest_torch.load(WEIGHTS / f"{stem}.safetensors")
    batch = nest_torch.load_batch(GOLDEN / "batches" / f"{batch_stem}.safetensors")
    out = model.predict(batch)
    got = {
        "loc_sum": out.loc.double().sum().item(),
        "loc_abs_sum": out.loc.double().abs().sum().item(),
        "scale_sum": out.scale.double().sum().item(),
        "logits_sum": out.logits.double().sum().item(),
        "fa_abs_sum": out.fa.double().abs().sum().item(),
    }
    for key, value in got.items():
        assert value == pytest.approx(want[key], rel=1e-5, abs=1e-4), key
    assert out.probs.argmax(1).tolist() == want["best"]
    if "entries" in want:
        assert int(out.incidence.sum()) == want["entries"]
        assert int(out.shortcut.sum()) == want["shortcuts"]
        assert out.alpha.double().sum().item() == pytest.approx(want["alpha_sum"], rel=1e-6)
        assert out.clustering.double().sum().item() == pytest.approx(
            want["clustering_sum"], rel=1e-6
        )


@pytest.mark.parametrize("case", RUST_GRADIENTS, ids=lambda c: c[0])
def test_gradients_match_rust_reference(case: tuple[str, float, float, dict]) -> None:
    """Eval sampling with autograd on: the loss and the STE gradients equal Rust's."""
    stem, total, prior, norms = case
    model = nest_torch.load(WEIGHTS / f"{stem}.safetensors")
    name = "highway-test" if stem.startswith("highway") else f"{stem}-test"
    batch = nest_torch.load_batch(GOLDEN / "batches" / f"{name}.safetensors")
    _, parts = nest_torch.model_loss(model, batch, sampling="eval", seed=0)
    assert parts.total.item() == pytest.approx(total, rel=1e-5, abs=1e-5)
    assert parts.prior.item() == pytest.approx(prior, rel=1e-5, abs=1e-7)
    parts.total.backward()
    params = dict(model.named_parameters())
    for key, norm in norms.items():
        grad = params[key].grad
        assert grad is not None, key
        assert grad.double().norm().item() == pytest.approx(norm, rel=1e-3), key


def test_training_gradients_reach_the_neuromodulators() -> None:
    """Train sampling: the straight-through weights carry gradient to C, Π_α and Π_β."""
    model = nest_torch.load(WEIGHTS / "highway.safetensors").train()
    batch = nest_torch.load_batch(GOLDEN / "batches" / "highway-test.safetensors")
    g = torch.Generator().manual_seed(0)
    out, parts = nest_torch.model_loss(model, batch, sampling="train", generator=g)
    parts.total.backward()
    for key in ("forming.pi_alpha.0.weight", "forming.pi_beta.0.weight", "forming.w_c.weight",
                "forming.w_c.bias", "pooling.layers.0.lambda.0.weight"):
        grad = dict(model.named_parameters())[key].grad
        assert grad is not None and grad.abs().sum() > 0, key
    # Train draws come from the generator: a second generator state gives other draws.
    again = model(batch, sampling="train", generator=g)
    assert not torch.equal(again.eta, out.eta)
    assert torch.all((out.eta > 0) & (out.eta <= 1))


def test_alpha_slope_floor_hand_values() -> None:
    # Rust's `alpha_slope_floor_keeps_the_value_and_lifts_only_a_flat_slope`: the value is
    # sigma(z), the gradient max(sigma'(z), kappa).
    from nest_torch.forming import alpha_with_slope_floor

    for kappa, slopes in [(0.0, [1.2338e-4, 0.25, 0.045177]), (0.05, [0.05, 0.25, 0.05])]:
        z = torch.tensor([-9.0, 0.0, 3.0], requires_grad=True)
        alpha = alpha_with_slope_floor(z, kappa)
        alpha.sum().backward()
        assert torch.allclose(alpha.detach(), torch.tensor([1.2339e-4, 0.5, 0.952574]), atol=1e-6)
        assert torch.allclose(z.grad, torch.tensor(slopes), atol=1e-6)


def test_ranked_alpha_input_hand_values() -> None:
    # The case of Rust's `ranked_alpha_input_adds_the_largest_values_of_each_column`:
    # C = [[0.2, 0.9], [0.4, 0.6], [0.9, 0.3], [padded]], R = 4, rank-major.
    from nest_torch.forming import ALPHA_RANKS, alpha_input, alpha_width

    assert ALPHA_RANKS == 4
    c = torch.tensor([[[0.2, 0.9], [0.4, 0.6], [0.9, 0.3], [0.0, 0.0]]])
    valid = torch.tensor([[1.0, 1.0, 1.0, 0.0]])
    x = alpha_input("ranked", c, valid)
    assert x.shape == (1, 4, alpha_width("ranked", 2)) == (1, 4, 15)
    assert torch.equal(x[..., :7], alpha_input("scene", c, valid))
    want = torch.tensor([0.9, 0.9, 0.4, 0.6, 0.2, 0.3, 0.0, 0.0])
    assert torch.equal(x[0, :, 7:], want.expand(4, 8))
    # Narrower than R, with a masked padded row holding a large value.
    x2 = alpha_input("ranked", torch.tensor([[[0.3], [0.95]]]), torch.tensor([[1.0, 0.0]]))
    assert torch.equal(x2[0, 0, 4:], torch.tensor([0.3, 0.0, 0.0, 0.0]))


def test_anchor_sigma_sets_the_anchored_kernel_and_round_trips():
    """The anchored variant's ``sigma`` (Rust ``Clustering::Anchored { sigma }``): written inside
    the variant, rejected when not positive; with ``W_c = 0`` (every cosine 0) the anchored
    ``C`` equals its formula computed here from the positions alone,
    ``C_ij = mean_{m in group j} exp(-|x_i - x_m|^2 / (2 sigma^2)) / 2`` (group ``j``: anchor
    ``j`` and its two nearest agents), with ``sigma`` 10 m in the presets."""
    from nest_torch.forming import HypergraphForming

    cfg = NestConfig.highway()
    set_cfg = cfg.replace(clustering=Clustering("anchored", sigma=2.0))
    assert '"clustering":{"anchored":{"sigma":2.0}}' in set_cfg.to_json()
    assert NestConfig.from_json(set_cfg.to_json()) == set_cfg
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConfigError) as err:
            cfg.replace(clustering=Clustering("anchored", sigma=bad))
        assert err.value.field == "clustering"
    pos = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [0.0, 3.0], [6.0, 0.0]]])
    groups = [[0, 1, 2], [1, 0, 2], [2, 0, 1], [3, 1, 0]]
    small = cfg.replace(clustering=Clustering("anchored", sigma=0.7))
    for c, sigma in ((cfg, 10.0), (set_cfg, 2.0), (small, 0.7)):
        forming = HypergraphForming(c).double()
        with torch.no_grad():
            forming.w_c.weight.zero_()
            forming.w_c.bias.zero_()
        fa = torch.randn(1, 4, c.hidden, dtype=torch.float64)
        got = forming.clustering(fa, torch.ones(1, 4, dtype=torch.float64), pos.double())
        d2 = (pos[0, :, None, :] - pos[0, None, :, :]).double().square().sum(-1)
        a = 0.5 * torch.exp(-d2 / (2.0 * sigma * sigma))
        for j, g in enumerate(groups):
            want = a[:, g].mean(1)
            torch.testing.assert_close(got[0, :4, j], want, atol=1e-12, rtol=0)


def test_relative_readout_reads_only_the_targets_co_members():
    """``readout = "target_relative"`` (Rust ``readout::RelativeReadout``): agents outside the
    target's hyperedges change nothing; moving a co-member changes ``F_i``; a target alone
    reads its own row, ``F_i = V_0 + W_o (W_v (F_a,0 + G(0)) + b_v) + b_o``."""
    from nest_torch.model import RelativeReadout

    cfg = NestConfig.highway().replace(readout="target_relative", hidden=16, heads=2)
    assert NestConfig.from_json(cfg.to_json()) == cfg
    torch.manual_seed(3)
    r = RelativeReadout(cfg).double()
    b, n, d, s = 1, 5, cfg.hidden, 3
    fa = torch.randn(b, n, d, dtype=torch.float64)
    agents = torch.randn(b, n, 2, 8, dtype=torch.float64) * 5.0
    inc = torch.zeros(b, n, s, dtype=torch.float64)
    inc[0, [0, 2], 0] = 1.0  # the target and agent 2 share hyperedge 0
    inc[0, [3, 4], 1] = 1.0  # 3 and 4 are grouped without the target
    v0 = torch.randn(b, d, dtype=torch.float64)
    base = r(v0, fa, agents, inc)
    fa2, agents2 = fa.clone(), agents.clone()
    fa2[0, [1, 3, 4]] = -3.0 * fa2[0, [1, 3, 4]] + 1.0
    agents2[0, [1, 3, 4], -1, :4] += 7.5
    assert torch.equal(r(v0, fa2, agents2, inc), base)
    agents3 = agents.clone()
    agents3[0, 2, -1, 0] += 7.5
    assert (r(v0, fa, agents3, inc) - base).abs().max() > 1e-6
    alone = torch.zeros_like(inc)
    got = r(v0, fa, agents, alone)
    g0 = r.geometry(torch.zeros(1, 4, dtype=torch.float64))[0]
    w, bias = r.attn.in_proj_weight, r.attn.in_proj_bias
    value = w[2 * d:] @ (fa[0, 0] + g0) + bias[2 * d:]
    want = v0[0] + r.attn.out_proj.weight @ value + r.attn.out_proj.bias
    torch.testing.assert_close(got[0], want, atol=1e-10, rtol=0)
