"""Scene validation: bad input stops before any work, with a message naming the field and the allowed values."""

import numpy as np
import pytest

from warpcapsule import scene as sc


def test_defaults_round_trip():
    s = sc.default()
    assert s.membrane.G == 0.05 and tuple(s.capsule.grid) == (16, 8)
    again = sc.load(text=s.to_toml())
    assert again.to_dict() == s.to_dict()


def test_parse_grids():
    assert sc.parse_grids("16x8, 24x12") == [(16, 8), (24, 12)]
    with pytest.raises(sc.SceneError, match="--seed-grids = '16-8': must be written NxM"):
        sc.parse_grids("16x8,16-8", "--seed-grids")
    with pytest.raises(sc.SceneError, match="N >= 4"):
        sc.parse_grids("2x8")


@pytest.mark.parametrize(
    "text, field, allowed",
    [
        ("[membrane]\nG = 0.0", "membrane.G", "> 0"),
        ("[membrane]\nG = -1", "membrane.G", "> 0"),
        ("[membrane]\nlaw = 'mooney'", "membrane.law", "'seed', 'skalak', 'neo-hookean'"),
        ("[capsule]\ngrid = [3, 8]", "capsule.grid", "N >= 4"),
        ("[capsule]\ngrid = [16, 2]", "capsule.grid", "M >= 3"),
        ("[capsule]\ngrid = [16]", "capsule.grid", "[N, M]"),
        ("[capsule]\nshape = 'cube'", "capsule.shape", "'sphere', 'spheroid', 'table'"),
        ("[capsule]\nshape = 'table'", "capsule.profile", "evans-fung"),
        ("[capsule]\naspect = 2.0", "capsule.aspect", "spheroid"),
        ("[flow]\nviscosity_ratio = 5e4", "flow.viscosity_ratio", "must be in [0.01, 10000]"),
        ("[time]\nintegrator = 'leapfrog'", "time.integrator", "'euler'"),
        ("[time]\ndt = 'fast'", "time.dt", '"auto"'),
        ("[time]\ndt = 'auto'\nintegrator = 'rk2'", "time.dt", "'rk23'"),
        ("[time]\ndt = 0", "time.dt", ">= 1e-09"),
        ("[output]\nevery = 0", "output.every", ">= 1"),
        ("[membrane]\nfoo = 1", "membrane.foo", "allowed keys of [membrane] are law, G"),
        ("[mebrane]\nG = 1", "mebrane", "allowed sections are capsule"),
        ("[membrane]\nG = 'big'", "membrane.G", "type"),
        ("[numerics]\nnear_rings = 7", "numerics.near_rings", "0, 1, 2, 3"),
        ("[capsule]\ngrid = [15, 8]", "capsule.grid", "N must be even"),
    ],
)
def test_bad_scene_names_field(text, field, allowed):
    with pytest.raises(sc.SceneError) as e:
        sc.load(text=text)
    msg = str(e.value)
    assert msg.startswith(field), msg
    assert allowed in msg, msg


def test_overrides_parse_and_validate():
    s = sc.load(text="", overrides=sc.parse_overrides(["membrane.G=0.1", "capsule.grid=[24, 12]", "time.integrator=rk4", "time.dt=0.01"]))
    assert s.membrane.G == 0.1 and tuple(s.capsule.grid) == (24, 12) and s.time.integrator == "rk4"
    with pytest.raises(sc.SceneError, match="membrane.G"):
        sc.load(text="", overrides=sc.parse_overrides(["membrane.G=0"]))
    with pytest.raises(sc.SceneError, match="section.key=value"):
        sc.parse_overrides(["membrane.G"])


def test_scene_is_frozen():
    s = sc.default()
    with pytest.raises(Exception):
        s.membrane.G = 1.0


def test_replace_returns_validated_copy():
    s = sc.default()
    s2 = s.replace(**{"membrane.G": 0.2})
    assert s2.membrane.G == 0.2 and s.membrane.G == 0.05
    with pytest.raises(sc.SceneError):
        s.replace(**{"membrane.G": -0.2})


def test_several_capsules():
    s = sc.load(text="[[capsule]]\ncenter = [-2.0, 0.0, 0.0]\n[[capsule]]\ncenter = [2.0, 0.0, 0.0]\n")
    assert len(s.capsules) == 2 and tuple(s.capsules[1].center) == (2.0, 0.0, 0.0)
    with pytest.raises(sc.SceneError, match="membrane.forces"):
        sc.load(text="[[capsule]]\n[[capsule]]\n[membrane]\nforces = 'seed'\n")


def test_readme_lists_every_scene_key():
    """The README's key table is the schema's (regenerate with scene.schema_markdown())."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert sc.schema_markdown() in readme


def test_scenes_pickle_and_compare_equal():
    """A scene (every section) survives pickle and deepcopy equal, with the same hash: it can travel to
    a process pool or a distributed worker."""
    import copy
    import pickle

    from warpcapsule import cli

    scenes = [sc.default(), sc.load(text="[[capsule]]\ncenter = [-2.0, 0.0, 0.0]\n[[capsule]]\ncenter = [2.0, 0.0, 0.0]\n")]
    scenes += [sc.load(text=p.read_text()) for p in cli.bundled_scenes().values()]
    for s in scenes:
        for again in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s), copy.copy(s)):
            assert again == s and hash(again) == hash(s)
            assert again.membrane.G == s.membrane.G and again.to_toml() == s.to_toml()
    sec = pickle.loads(pickle.dumps(scenes[0].membrane))
    assert sec == scenes[0].membrane
    with pytest.raises(AttributeError, match="membrane.nope"):
        sec.nope


def test_the_bundled_default_scene_is_the_schema_default():
    """One source of truth: `warpcapsule run` with no scene, `warpcapsule run default`, `scene.default()`
    and the README's key table all mean the same scene (the bundled file writes the defaults out)."""
    from warpcapsule import cli

    _, text = cli.resolve_scene("default")
    assert sc.load(text=text) == sc.default()
    assert sc.default().time.dt == "auto" and sc.default().time.integrator == "rk23"


def test_numpy_values_become_python_ones_and_the_scene_writes_valid_toml():
    """A scene built from numpy scalars (a script's np.float64 time step, np.int64 grid) holds Python
    values and writes TOML that reads back equal: sweeps and run files carry a scene as TOML."""
    import numpy as np

    s = sc.from_dict({"time": {"dt": np.float64(0.00123), "t_end": 1.0, "integrator": "rk2"},
                      "capsule": {"grid": [np.int64(16), 8]}})
    assert type(s.time.dt) is float and all(type(v) is int for v in s.capsule.grid)
    assert sc.load(text=s.to_toml()) == s


def test_lattice_centers():
    """placement.lattice_centers: the first n sites of the smallest cube holding them, neighbours 2 + gap
    apart, centred on the origin; bad input refused by name."""
    from warpcapsule import placement
    from warpcapsule.errors import SceneError

    c = placement.lattice_centers(8, 0.3)
    assert c.shape == (8, 3) and np.allclose(c.mean(0), 0.0)
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    assert np.isclose(d[d > 0].min(), 2.3) and np.isclose(d.max(), 2.3 * np.sqrt(3))
    assert placement.lattice_centers(9, 0.5).shape == (9, 3)  # a 3 x 3 x 3 cube, the first 9 sites
    with pytest.raises(SceneError, match="lattice: n = 0"):
        placement.lattice_centers(0, 0.3)


def test_per_capsule_tables_equal_the_whole_mesh():
    """grid.Mesh.build_tables and Mesh.near, computed capsule by capsule (each distinct grid once: 1000
    capsules of 32x16 set up in seconds, not minutes), equal the whole-mesh functions on a mixed scene
    (latlong 8x4 twice, one with its poles on x, 12x6 and a geodesic s = 2), ring depths 0-2."""
    from warpcapsule import grid as gm
    from warpcapsule import mesh as wm

    d = {"capsule": [{"grid": [8, 4], "center": [0, 0, 0]}, {"mesh": "geodesic", "subdivisions": 2, "center": [4, 0, 0]},
                     {"grid": [8, 4], "center": [0, 4, 0], "grid_axis": "x"}, {"grid": [12, 6], "center": [0, 0, 5]},
                     {"grid": [8, 4], "center": [0, 8, 0]}]}
    m = wm.build_mesh(sc.from_dict(d))
    for a, b in zip(gm.triangle_edges(m.triangles), (m.edges, m.tri_edge, m.edge_tri_start, m.edge_tri)):
        np.testing.assert_array_equal(a, b)
    for rings in (0, 1, 2):
        for a, b in zip(gm.near_lists(m.n_nodes, m.elements, m.triangles, m.tri_element, rings), m.near(rings)):
            np.testing.assert_array_equal(a, b)
    assert not gm.build_grid(8, 4).triangles.flags.writeable  # the shared grid is read-only
