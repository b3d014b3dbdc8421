"""The validity block (gasgrain.scenes.validity) on synthetic fields: every criterion can fail
and pass, fractions and locations are those of the fields constructed, and the shading helpers
draw what the block says. Pure NumPy; no solve (the cell wiring is tested with the cell)."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gasgrain.scenes.validity import (  # noqa: E402
    CRITERIA, CellFields, CellSettings, WallSlip, assess, assess_scene, shade_field,
    shade_profile)


NR, NZ = 40, 8
R_IN, R_OUT = 105.0, 114.0
RF = np.linspace(R_IN, R_OUT, NR + 1)
RC = 0.5 * (RF[1:] + RF[:-1])
ZF = np.linspace(0.0, 10.0, NZ + 1)
ZC = 0.5 * (ZF[1:] + ZF[:-1])
VOL1 = RC * np.diff(RF)  # annulus volume per radian and depth


def fields_1d(nu, T=0.01, r_diss=None):
    nu = np.broadcast_to(np.asarray(nu, float), RC.shape).copy()
    T = np.broadcast_to(np.asarray(T, float), RC.shape).copy()
    return CellFields(r=RC, nu=nu, T=T, volume=VOL1, r_faces=RF, r_diss=r_diss)


def fields_2d(nu, T=0.01):
    nu = np.broadcast_to(np.asarray(nu, float), (NR, NZ)).copy()
    T = np.broadcast_to(np.asarray(T, float), (NR, NZ)).copy()
    return CellFields(r=RC, z=ZC, nu=nu, T=T, volume=VOL1, r_faces=RF, z_faces=ZF)


def clean(**kw):
    """Settings under which a moderate, hot, well-resolved cell violates nothing."""
    base = dict(packing=0.64, g0="torquato", tau_s=450.0, stokes=50.0, gap_over_radius=0.05)
    base.update(kw)
    return CellSettings(**base)


def outer_layer(frac_cells, lo, hi):
    """nu = lo, except the outermost ``frac_cells`` cells at hi."""
    nu = np.full(NR, lo)
    nu[NR - frac_cells:] = hi
    return nu


def test_clean_cell_violates_nothing():
    v = assess(fields_1d(0.3), clean())
    assert v.valid and v.violated == [] and v.warnings == []
    assert set(v.block["criteria"]) == set(CRITERIA)
    json.dumps(v.block)  # JSON-able as it stands


@pytest.mark.parametrize("dims", [1, 2])
def test_dense_flow_fraction_and_where(dims):
    nu = outer_layer(10, 0.3, 0.55)
    f = fields_1d(nu) if dims == 1 else fields_2d(nu[:, None])
    e = assess(f, clean()).block["criteria"]["dense_flow"]
    assert e["violated"]
    want = VOL1[-10:].sum() / VOL1.sum()
    assert e["fraction"] == pytest.approx(want, rel=1e-12)
    assert e["where"]["r_over_d"] == pytest.approx([RF[-11], R_OUT])
    assert e["r_intervals"] == [pytest.approx([RF[-11], R_OUT])]
    assert e["worst"] == pytest.approx(0.55)
    if dims == 2:
        assert e["where"]["z_over_d"] == pytest.approx([0.0, 10.0])
    assert not assess(fields_1d(0.48), clean()).block["criteria"]["dense_flow"]["violated"]


def test_packing_cs_beyond_and_torquato_at_limit():
    # Carnahan-Starling: nu runs past 0.64 (the 1D CS cell reaches 0.81)
    nu = outer_layer(4, 0.35, 0.81)
    v = assess(fields_1d(nu), clean(g0="carnahan_starling"))
    assert v.packing_reached() and "packing" in v.violated and not v.valid
    line = [w for w in v.warnings if w.startswith("packing")]
    assert len(line) == 1 and "0.810" in line[0] and "torquato" in line[0]
    # Torquato: bounded below 0.64, but within 1 % counts as at the limit
    assert assess(fields_1d(outer_layer(4, 0.35, 0.6399)), clean()).packing_reached()
    assert not assess(fields_1d(outer_layer(4, 0.35, 0.62)), clean()).packing_reached()
    # the limit is the chosen g0's
    assert assess(fields_1d(outer_layer(4, 0.35, 0.635)), clean(packing=0.636)).packing_reached()


def test_rdiss_fit_range_by_nu_and_by_k1_sign():
    nu = outer_layer(6, 0.3, 0.47)  # above 0.45 but k1 > 0 still (root 0.4708)
    e = assess(fields_1d(nu), clean()).block["criteria"]["rdiss_fit_range"]
    assert e["violated"] and e["fraction"] == pytest.approx(VOL1[-6:].sum() / VOL1.sum())
    # k1 < 0 alone: coefficients whose cubic turns negative at nu = 0.3
    k1 = (1.0, -1.0 / 0.3, 0.0, 0.0)
    e = assess(fields_1d(outer_layer(3, 0.2, 0.35)), clean(k1=k1)).block["criteria"][
        "rdiss_fit_range"]
    assert e["violated"] and e["where"]["r_over_d"][0] == pytest.approx(RF[-4])
    # dry: does not apply even at nu = 0.6
    e = assess(fields_1d(0.6), clean(tau_s=None, stokes=None)).block["criteria"][
        "rdiss_fit_range"]
    assert not e["violated"] and not e["applies"]
    # the R_diss detail: ratio to the value at the end of the fit
    rd = np.where(nu > 0.45, 30.0, 8.0)
    v = assess(fields_1d(nu, r_diss=rd), clean(r_diss_ref=12.0))
    assert "2.5 x" in v.block["criteria"]["rdiss_fit_range"]["detail"]


@pytest.mark.parametrize("dims", [1, 2])
def test_local_stokes(dims):
    # tau_s = 450: sqrt(T) < 10/450 = 0.0222 violates
    T = np.full(NR, 0.05**2)
    T[-5:] = 0.007**2
    if dims == 1:
        f = fields_1d(0.3, T)
    else:
        T2 = np.broadcast_to(T[:, None], (NR, NZ)).copy()
        T2[:, :2] = 0.05**2  # the cold cells only in the upper 6 rows
        f = fields_2d(0.3, T2)
    v = assess(f, clean())
    e = v.block["criteria"]["local_stokes"]
    assert e["violated"] and e["worst"] == pytest.approx(450 * 0.007)
    want = VOL1[-5:].sum() / VOL1.sum() * (1.0 if dims == 1 else 6 / NZ)
    assert e["fraction"] == pytest.approx(want, rel=1e-12)
    if dims == 2:
        assert e["where"]["z_over_d"] == pytest.approx([ZF[2], 10.0])
        assert v.masks["local_stokes"].sum() == 5 * 6
    assert not assess(f, clean(tau_s=5000.0)).block["criteria"]["local_stokes"]["violated"]
    dry = assess(f, clean(tau_s=float("inf"), stokes=float("inf")))
    assert not dry.block["criteria"]["local_stokes"]["applies"]
    assert not dry.block["criteria"]["local_stokes"]["violated"]


def test_cell_stokes():
    assert "cell_stokes" in assess(fields_1d(0.3), clean(stokes=0.5)).violated
    assert "cell_stokes" not in assess(fields_1d(0.3), clean(stokes=2.0)).violated


def test_small_slip_wall_only_with_the_linearised_walls():
    walls = (WallSlip("inner", R_IN, np.array(0.9)), WallSlip("outer", R_OUT, np.array(0.1)))
    v = assess(fields_1d(0.3), clean(large_slip=False, walls=walls))
    e = v.block["criteria"]["small_slip_wall"]
    assert e["violated"] and e["fraction"] == pytest.approx(0.5) and e["worst"] == 0.9
    assert e["where"]["walls"][0]["wall"] == "inner"
    assert not assess(fields_1d(0.3), clean(large_slip=True, walls=walls)).block[
        "criteria"]["small_slip_wall"]["violated"]
    small = (WallSlip("inner", R_IN, np.array(0.3)), WallSlip("outer", R_OUT, np.array(-0.4)))
    assert not assess(fields_1d(0.3), clean(large_slip=False, walls=small)).block[
        "criteria"]["small_slip_wall"]["violated"]
    # 2D: one value per wall cell along z
    xi = np.where(ZC > 7.0, 0.8, 0.2)
    w2 = (WallSlip("inner", R_IN, xi, ZC), WallSlip("outer", R_OUT, 0 * xi, ZC))
    e = assess(fields_2d(0.3), clean(large_slip=False, walls=w2)).block["criteria"][
        "small_slip_wall"]
    assert e["fraction"] == pytest.approx((ZC > 7.0).sum() / (2 * NZ))
    assert e["where"]["walls"][0]["z_over_d"] == pytest.approx([ZC[ZC > 7].min(), ZC.max()])


def test_gap_over_radius_is_a_geometry_note():
    v = assess(fields_1d(0.3), clean(gap_over_radius=9.0 / 109.5))
    e = v.block["criteria"]["gap_over_radius"]
    assert e["exceeded"] and e["fraction"] == 1.0 and e["scope"] == "geometry"
    assert not e["violated"] and v.violated == [] and v.valid and v.warnings == []
    assert len(v.notes) == 1 and "0.0822" in v.notes[0]
    assert v.block["geometry_notes"] == v.notes
    below = assess(fields_1d(0.3), clean(gap_over_radius=1 / 16))
    assert not below.block["criteria"]["gap_over_radius"]["exceeded"] and below.notes == []
    planar = assess(fields_1d(0.3), clean(gap_over_radius=0.0))
    assert not planar.violated and planar.notes == []


def test_one_warning_per_violated_criterion():
    nu = outer_layer(4, 0.35, 0.81)
    T = np.where(nu > 0.5, 1e-6, 0.01)
    v = assess(fields_1d(nu, T), clean(g0="carnahan_starling", gap_over_radius=0.082))
    assert len(v.warnings) == len(v.violated) == len(set(v.violated))
    assert set(v.violated) == {"dense_flow", "packing", "rdiss_fit_range", "local_stokes"}
    assert len(v.notes) == 1  # gap/radius: a note, not a warning


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="T has shape"):
        assess(CellFields(r=RC, nu=np.zeros(NR), T=np.zeros(NR - 1), volume=VOL1), clean())
    with pytest.raises(ValueError, match="needs z"):
        assess(CellFields(r=RC, nu=np.zeros((NR, NZ)), T=np.zeros((NR, NZ)), volume=VOL1),
               clean())


def test_shading_draws_the_block():
    nu = outer_layer(10, 0.3, 0.55)
    nu[:3] = 0.5  # two separate dense intervals
    v = assess(fields_1d(nu), clean())
    assert len(v.block["criteria"]["dense_flow"]["r_intervals"]) == 2
    fig, ax = plt.subplots()
    block = json.loads(json.dumps(v.block))  # works from summary.json
    assert shade_profile(ax, block, ["dense_flow", "gap_over_radius"]) == ["dense_flow"]
    spans = sorted((float(p.get_x()), float(p.get_x() + p.get_width())) for p in ax.patches)
    assert spans == [pytest.approx((R_IN, RF[3])), pytest.approx((RF[-11], R_OUT))]
    plt.close(fig)
    fig, ax = plt.subplots()
    assert shade_profile(ax, block) == ["dense_flow", "rdiss_fit_range"]
    assert len(ax.patches) == 4
    plt.close(fig)
    # nothing violated, nothing drawn
    fig, ax = plt.subplots()
    assert shade_profile(ax, assess(fields_1d(0.3), clean())) == [] and not ax.patches
    plt.close(fig)
    # field overlay: one extra mesh per shaded criterion
    v2 = assess(fields_2d(nu[:, None]), clean())
    fig, ax = plt.subplots()
    ax.pcolormesh(RC, ZC, v2.masks["dense_flow"].T.astype(float), shading="nearest")
    n0 = len(ax.collections)
    assert shade_field(ax, RC, ZC, v2) == ["dense_flow", "rdiss_fit_range"]
    assert len(ax.collections) == n0 + 2  # one outline per criterion (hatch: packing only)
    plt.close(fig)


# --------------------------------------------------------------------------- scene adapters
def _profile(scene, nu_fn, T=0.01):
    from gasgrain.geometry import make_radial_grid

    g = scene.geometry
    grid = make_radial_grid(g.kind, g.r_inner, g.r_outer, g.cells, g.stretch)
    r = grid.centres[1:-1]
    return {"r_over_d": r, "nu": nu_fn(r), "T_over_dU2": np.full(r.shape, T)}, grid


def test_assess_scene_reads_the_scene():
    from gasgrain.scenes.spec import load_scene

    cs = load_scene("microgravity-cell-1d", ["material.g0=carnahan_starling"])
    prof, grid = _profile(cs, lambda r: np.where(r > 113.0, 0.81, 0.35))
    v = assess_scene(cs, prof)
    e = v.block["criteria"]["packing"]
    assert v.block["g0"] == "carnahan_starling" and v.block["packing_limit"] == 0.64
    outer = grid.centres[1:-1] > 113.0
    assert e["violated"] and e["fraction"] == pytest.approx(
        grid.volumes[outer].sum() / grid.volumes.sum())
    assert e["where"]["r_over_d"][1] == pytest.approx(114.0)
    assert "gap_over_radius" not in v.violated  # P1's Fig. 2 cell: 9 / 109.5 > 1/15, a note
    assert v.block["criteria"]["gap_over_radius"]["exceeded"] and len(v.notes) == 1
    # R_diss detail: the CS R_diss at 0.81 against its value at 0.45
    assert " x its value at nu = 0.45" in v.block["criteria"]["rdiss_fit_range"]["detail"]
    # tau_s = St W: sqrt(T) = 0.1 gives 50 * 9 * 0.1 = 45 > 10
    assert not v.block["criteria"]["local_stokes"]["violated"]
    cold = assess_scene(cs, {**prof, "T_over_dU2": np.full(prof["nu"].shape, 1e-6)})
    assert cold.block["criteria"]["local_stokes"]["worst"] == pytest.approx(450 * 1e-3)
    dry = assess_scene(load_scene("microgravity-cell-dry"), prof)
    assert not dry.block["criteria"]["local_stokes"]["applies"]
    # small-slip walls: only with effects.large_slip = false
    lin = load_scene("microgravity-cell-1d", ["effects.large_slip=false"])
    xi = {"inner": 0.8, "outer": -0.2}
    assert "small_slip_wall" in assess_scene(lin, prof, wall_xi=xi).violated
    assert "small_slip_wall" not in assess_scene(cs, prof, wall_xi=xi).violated


def test_assess_scene_2d_fields():
    from gasgrain.scenes.spec import load_scene

    sc = load_scene("microgravity-cell", ["geometry.cells=16", "geometry.cells_z=4"])
    prof, grid = _profile(sc, lambda r: np.full(r.shape, 0.3))
    z = (np.arange(4) + 0.5) * sc.geometry.depth / 4
    nu = np.full((16, 4), 0.3)
    nu[-2:, 3] = 0.55  # the two outer cells of the top row
    f = {"r_over_d": prof["r_over_d"], "z_over_d": z, "nu": nu,
         "T_over_dU2": np.full((16, 4), 0.01)}
    v = assess_scene(sc, prof, f, wall_xi={"inner": np.zeros(4), "outer": np.zeros(4)})
    e = v.block["criteria"]["dense_flow"]
    vol = grid.volumes
    assert e["fraction"] == pytest.approx(vol[-2:].sum() / vol.sum() / 4)
    assert e["where"]["z_over_d"] == pytest.approx([7.5, 10.0])
    assert v.masks["dense_flow"].sum() == 2


def test_module_examples_run():
    import doctest

    import gasgrain.scenes.validity as mod

    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 3 and res.failed == 0
