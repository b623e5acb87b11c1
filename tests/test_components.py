"""The component registries and their composition (warpcapsule/components, registry.py): every entry
is reachable by its scene name, a bad name is refused naming the key, a plain scene runs only the
passes it needs, far fields agree with each other, and the flow is a device parameter."""

import numpy as np
import pytest
import warp as wp

from helpers import make_model, sphere_nodes
from warpcapsule import scene as sc
from warpcapsule.components import FAR_FIELDS, FORCES, NEAR_FIELDS, SOLVES
from warpcapsule.components.solve import ExplicitSolve
from warpcapsule.errors import SceneError
from warpcapsule.mesh import MESHES


@pytest.mark.parametrize("registry, key", [(FORCES, "membrane.forces"), (FAR_FIELDS, "numerics.far_field"),
                                           (MESHES, "capsule.mesh")])
def test_scene_keys_offer_the_registry(registry, key):
    sec, name = key.split(".")
    spec = sc.SCHEMA[sec][name]
    assert set(registry.names()) <= set(spec.choices)
    with pytest.raises(SceneError, match=f"^{key} = 'nope': allowed values are "):
        sc.load(text=f"[{sec}]\n{name} = 'nope'\n")
    with pytest.raises(SceneError, match=f"^{registry.field} = 'nope'"):
        registry.get("nope")


def test_every_forces_entry_names_a_near_field():
    for name in FORCES:
        assert FORCES.get(name).near_field in NEAR_FIELDS


@pytest.mark.parametrize("forces, passes", [
    ("energy", ["refine_nodes", "triangle_forces", "gather_node_forces", "restrict_forces", "nodal_density",
                "triangle_sources_fem", "edge_sources", "all_pairs", "near_correction", "volume_correction"]),
    ("seed", ["node_tensions_seed", "pole_tensions_seed", "element_tractions_seed", "triangle_sources_seed",
              "edge_sources", "all_pairs", "near_correction_seed"]),
])
def test_a_plain_scene_runs_only_what_it_needs(forces, passes):
    """One capsule, lambda = 1, no outputs asked: no double layer, no cross-capsule pass, no analysis."""
    m = make_model(**{"capsule.grid": [8, 4], "membrane.forces": forces})
    vel = m.velocity()
    assert isinstance(vel, SOLVES.get("explicit")) and vel.pass_names == passes


# direct: the reference here (its known answers, the sphere's Stokeslet integrals, in test_single_layer.py);
# ewald: the periodic sum (test_ewald.py)
@pytest.mark.parametrize("name", [n for n in FAR_FIELDS if n not in ("direct", "ewald")])
def test_every_far_field_equals_the_direct_sum(device, name):
    m = make_model(device, **{"capsule.grid": [12, 6]})
    x = sphere_nodes(m)
    dens = np.random.default_rng(2).standard_normal(x.shape)
    xa = wp.array(x, dtype=m.types.vec3, device=device)
    u = ExplicitSolve(m, far_field=name).single_layer(xa, dens)
    ref = ExplicitSolve(m, far_field="direct").single_layer(xa, dens)
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_outputs_are_named_and_a_missing_one_says_what_exists():
    vel = make_model(**{"capsule.grid": [8, 4]}).velocity()
    assert vel.forces.output("F") is vel.forces.outputs["F"]
    with pytest.raises(KeyError, match="membrane forces 'energy' has no output 'elem_f'; it has .*F, ") :
        vel.forces.output("elem_f")


def test_the_shear_rate_is_a_device_parameter(device):
    """The same velocity object (no rebuild, no recapture) follows a change of the flow's rate:
    at rest u = k(t) (y, 0, 0)."""
    m = make_model(device, **{"capsule.grid": [8, 4], "flow.schedule": [[0.0, 1.0], [0.5, -2.0]]})
    vel = m.velocity()
    u = wp.zeros(m.n_nodes, dtype=m.types.vec3, device=device)
    for t, k in ((0.0, 1.0), (0.7, -2.0), (0.5, -2.0), (0.2, 1.0)):
        m.flow.set_time(t)
        vel(m.arrays["X"], u)
        np.testing.assert_allclose(u.numpy()[:, 0], k * m.X[:, 1], atol=1e-13)
    vel(m.arrays["X"], u, m.flow.zero)
    np.testing.assert_allclose(u.numpy(), 0.0, atol=1e-13)


def _host_calls(velocity, model, monkeypatch):
    """How many host calls one velocity evaluation makes that a CUDA graph capture cannot hold: reads and
    writes of Warp arrays from the host (numpy, assign, list: on a GPU each is a copy), BVH refits
    (wp.Mesh.refit, wp.Bvh.refit) and hash-grid builds (wp.HashGrid.build), host-driven. Two evaluations: the second
    is what a replayed step does (the first may set up)."""
    calls = [0]
    targets = [(wp.array, n) for n in ("numpy", "assign", "list")] + [(wp.Mesh, "refit"), (wp.Bvh, "refit"), (wp.HashGrid, "build")]
    for owner, name in targets:
        real = getattr(owner, name)

        def spy(self, *a, _real=real, **k):
            calls[0] += 1
            return _real(self, *a, **k)

        monkeypatch.setattr(owner, name, spy)
    x = wp.array(model.X, dtype=model.types.vec3, device=model.device)
    u = wp.zeros(model.n_nodes, dtype=model.types.vec3, device=model.device)
    velocity(x, u)
    velocity(x, u)
    monkeypatch.undo()
    return calls[0]


GEO2 = {"mesh": "geodesic", "subdivisions": 2}
PAIR = [{"center": [0, 0, 0], **GEO2}, {"center": [3, 0, 0], **GEO2}]


@pytest.mark.parametrize("scene, capturable", [
    ({"capsule": GEO2}, True),
    ({"capsule": {"grid": [8, 4]}, "membrane": {"forces": "seed"}}, True),
    ({"capsule": GEO2, "membrane": {"bending": 0.01}}, True),
    ({"capsule": GEO2}, True),
    ({"capsule": GEO2, "flow": {"viscosity_ratio": 3.0}}, False),
    ({"capsule": PAIR}, False),
    ({"capsule": PAIR, "numerics": {"cross_near": False}}, True),
    ({"capsule": PAIR, "numerics": {"cross_near": False, "repulsion": 1.0}}, False),
    ({"capsule": GEO2, "domain": {"type": "periodic", "box": [4.0, 4.0, 4.0], "ewald_fourier": "spectral"}}, False),
], ids=["one", "seed", "bending", "mixed", "lambda3", "pair", "pair-far-only", "pair-repulsion", "periodic"])
def test_a_step_is_captured_only_where_it_is_device_work(scene, capturable, monkeypatch, request):
    """Fixed steps on a GPU are captured as CUDA graphs where the solve says `capturable`; that must mean an
    evaluation makes no host call a capture cannot hold (it would bake in a copy into freed host memory, or
    read values not yet computed). Checked on the CPU by counting those calls in two evaluations: none
    where capturable, some in every scene that is not (GMRES's right-hand side, the BVH refit of the near
    field or the repulsion between capsules, the periodic box's hash grid), so the count sees each one."""
    from warpcapsule import model as mdl

    precision = "mixed" if request.node.callspec.id == "mixed" else "fp64"
    m = mdl.Model.from_scene(sc.from_dict(scene), precision=precision)
    v = m.velocity()
    assert v.capturable is capturable
    calls = _host_calls(v, m, monkeypatch)
    assert (calls == 0) is capturable, calls
