"""Stretched layers (Navier-Stokes meshes) on the shared geometries."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import mesher_core as mc
from mesher_core.wedges import LayerLaw

from test_frod import assert_conforming


@pytest.fixture(scope="module")
def geometries(shared_dir):
    return {p.stem: mc.load_geometry(p) for p in sorted((shared_dir / "geometries").glob("*ns.json"))}


@pytest.fixture(scope="module")
def meshes(geometries):
    return {name: mc.generate(g) for name, g in geometries.items()}


def _strip(mesh, x, side, width):
    """Layer cells whose centroid lies within width/2 of x on one side (y > 0 or y < 0)."""
    centroid = mesh.points[mesh.triangles].mean(axis=1)
    layer = mesh.cell_data["layer"]
    return np.flatnonzero((layer >= 0) & (np.abs(centroid[:, 0] - x) < width / 2)
                          & (np.sign(centroid[:, 1]) == side))


def _heights(mesh, cells):
    p = mesh.points[mesh.triangles[cells]]
    edges = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2)
    return 2.0 * np.abs(mesh.areas()[cells]) / edges.max(axis=1)


@pytest.mark.parametrize("name", ["naca0012-wake-ns", "three-element-ns", "channel-bump-ns"])
def test_stretched_meshes_are_conforming(meshes, geometries, name):
    mesh = meshes[name]
    assert_conforming(mesh, geometries[name])
    assert (mesh.cell_data["layer"] >= 0).sum() > 0.05 * mesh.n_triangles


def test_layer_law_matches_the_algorithm_page():
    # the paper's example: delta = 0.1, Sigma = 10 and H ~ 0.037 chord give q ~ 1.33, 8 layers
    law = LayerLaw(0.1, 10.0, 0.037)
    assert law.growth == pytest.approx(1.333, abs=0.001)
    assert law.n_layers == 8
    d = np.cumsum([0.0] + [law.first_height * law.growth ** n for n in range(7)])
    np.testing.assert_allclose(law.height(d), law.first_height * law.growth ** np.arange(8))
    assert np.sum(law.first_height * law.growth ** np.arange(8)) == pytest.approx(0.1, rel=0.02)


def test_naca_wake_mid_chord_layers(meshes, geometries):
    mesh = meshes["naca0012-wake-ns"]
    law = mesh.info["layers"]
    aspect = mc.cell_quality(mesh)["aspect_ratio"]
    face = law["longest_wall_face"]
    for side in (1, -1):
        cells = _strip(mesh, 0.5, side, face)
        layers = mesh.cell_data["layer"][cells]
        first = cells[layers == 0]
        assert len(first) >= 1
        assert aspect[first].max() >= 800
        assert abs(len(np.unique(layers)) - law["K"]) <= 1
        heights = np.array([np.median(_heights(mesh, cells[layers == k]))
                            for k in range(int(layers.max()) + 1)])
        np.testing.assert_allclose(heights[1:] / heights[:-1], law["q"], rtol=0.10)


def test_exact_law_hits_the_first_cell_height(meshes):
    mesh = meshes["naca0012-wake-ns"]
    law = mesh.info["layers"]
    cells = _strip(mesh, 0.5, 1, law["longest_wall_face"])
    first = _heights(mesh, cells[mesh.cell_data["layer"][cells] == 0])
    assert np.median(first) == pytest.approx(law["first_height"], rel=0.05)


def test_supercircle_law_runs_and_reports_its_deviation(geometries):
    geometry = geometries["naca0012-wake-ns"]
    layers = dataclasses.replace(geometry.layers, law="supercircle")
    mesh = mc.generate(dataclasses.replace(geometry, layers=layers))
    assert mesh.info["layers"]["law"] == "supercircle"
    law = LayerLaw(layers.thickness, layers.max_aspect_ratio, mesh.info["layers"]["longest_wall_face"],
                   "supercircle")
    exact = LayerLaw(layers.thickness, layers.max_aspect_ratio, law.longest_face)
    # heights at the geometric law's interfaces: the paper's law is off by up to ~40 % near the
    # wall at Sigma = 1000 (algorithm page); measure and bound it
    n = np.arange(exact.n_layers)
    interfaces = exact.first_height * (exact.growth ** n - 1) / (exact.growth - 1)
    deviation = np.abs(law.height(interfaces) / exact.height(interfaces) - 1)
    assert 0.0 < deviation.max() < 1.0
    assert (mesh.cell_data["layer"] >= 0).any()


def test_wake_carries_stretched_cells_on_both_sides(meshes):
    mesh = meshes["naca0012-wake-ns"]
    aspect = mc.cell_quality(mesh)["aspect_ratio"]
    centroid = mesh.points[mesh.triangles].mean(axis=1)
    behind = (centroid[:, 0] > 1.05) & (mesh.cell_data["layer"] >= 0)
    for side in (1, -1):
        cells = behind & (np.sign(centroid[:, 1]) == side)
        assert cells.sum() > 50 and aspect[cells].max() > 50


def test_layer_cells_keep_near_right_angles(meshes):
    mesh = meshes["naca0012-wake-ns"]
    max_angle = mc.cell_quality(mesh)["max_angle"]
    layer = mesh.cell_data["layer"] >= 0
    assert np.mean(max_angle[layer] <= 100) >= 0.95


def test_naca_wake_max_angle(meshes):
    max_angle = mc.cell_quality(meshes["naca0012-wake-ns"])["max_angle"]
    assert max_angle.max() <= 130 and (max_angle > 150).sum() == 0


def _nearest_curve(points, geometry, names):
    best = np.full(len(points), np.inf)
    which = np.full(len(points), -1)
    for k, name in enumerate(names):
        wall = geometry.curve(name).points
        d = np.min(np.linalg.norm(points[:, None, :] - wall[None, :, :], axis=2), axis=1)
        which = np.where(d < best, k, which)
        best = np.minimum(best, d)
    return which


def test_three_element_layers_on_every_element_and_never_shared(meshes, geometries):
    geometry = geometries["three-element-ns"]
    mesh = meshes["three-element-ns"]
    walls = [c.name for c in geometry.curves if c.kind == "wall"]
    layer_cells = np.flatnonzero(mesh.cell_data["layer"] >= 0)
    owner = _nearest_curve(mesh.points, geometry, walls)[mesh.triangles[layer_cells]]
    for k in range(len(walls)):
        assert (owner[:, 0] == k).sum() > 100, walls[k]
    # each layer cell belongs to one body: its three nodes are nearest to the same wall
    assert np.mean((owner[:, 0] == owner[:, 1]) & (owner[:, 1] == owner[:, 2])) > 0.995


def test_three_element_max_angle(meshes):
    assert mc.cell_quality(meshes["three-element-ns"])["max_angle"].max() <= 140


def _layers_at_longest_faces(mesh, geometry, share=0.9):
    """Layers counted over the middle of every wall face at least ``share`` of the longest:
    the distinct layer indices of the layer cells in the face's column on its fluid side."""
    layer = mesh.cell_data["layer"]
    centroid = mesh.points[mesh.triangles].mean(axis=1)
    longest = mesh.info["layers"]["longest_wall_face"]
    reach = 1.5 * geometry.layers.thickness
    counts = []
    for curve in geometry.curves:
        if curve.kind != "wall":
            continue
        a = curve.points
        b = np.roll(a, -1, axis=0) if curve.closed else a[1:]
        a = a[:len(b)]
        length = np.linalg.norm(b - a, axis=1)
        for i in np.flatnonzero(length >= share * longest):
            along = (b[i] - a[i]) / length[i]
            rel = centroid - a[i]
            s = rel @ along / length[i]
            d = rel @ np.array([-along[1], along[0]])
            column = (layer >= 0) & (s > 0.3) & (s < 0.7) & (np.abs(d) < reach)
            if not column.any():
                continue
            side = np.sign(d[column][np.argmin(np.abs(d[column]))])  # the face's own cells
            counts.append(len(np.unique(layer[column & (np.sign(d) == side)])))
    return np.array(counts)


def _every_other_wall_node(document):
    coarse = json.loads(json.dumps(document))
    for curve in coarse["curves"]:
        if curve["kind"] == "wall":
            curve["points"] = curve["points"][::2]
    return coarse


def test_three_element_at_the_papers_resolution_has_8_layers_where_faces_are_longest(shared_dir):
    # The paper's 8 layers (delta = 0.1, Sigma = 10) need H ~ 0.037 chord; the shared geometry
    # has twice the paper's wall nodes (H = 0.0179). With every other wall node, H = 0.0358 and
    # the same law and builder give the paper's count.
    document = json.loads((shared_dir / "geometries" / "three-element-ns.json").read_text())
    geometry = mc.load_geometry(_every_other_wall_node(document))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    assert mesh.info["layers"]["longest_wall_face"] == pytest.approx(0.0358, abs=0.0005)
    assert mesh.info["layers"]["K"] == 8
    counts = _layers_at_longest_faces(mesh, geometry)
    assert len(counts) >= 10 and np.all(np.abs(counts - 8) <= 1), counts
    assert mc.cell_quality(mesh)["max_angle"].max() <= 140


@pytest.mark.xfail(strict=True, reason="issue 4 open: the page's law with this geometry's "
                   "longest wall face (H = 0.0179) gives K = 15 and 15-16 layers there, not the "
                   "paper's 8 (which needs H ~ 0.037, as at the paper's resolution: see the test "
                   "above); taking H from the isotropic spacing at the layer's edge (0.028) "
                   "would give 10 here and halve K on naca0012-wake-ns")
def test_three_element_layer_count(meshes, geometries):
    counts = _layers_at_longest_faces(meshes["three-element-ns"], geometries["three-element-ns"])
    assert len(counts) >= 5 and np.all(np.abs(counts - 8) <= 1), counts


def test_channel_layers_along_the_bottom_only(meshes, geometries):
    mesh = meshes["channel-bump-ns"]
    geometry = geometries["channel-bump-ns"]
    layer_cells = np.flatnonzero(mesh.cell_data["layer"] >= 0)
    bottom = geometry.curve("bottom").points
    top = geometry.curve("top").points
    centroid = mesh.points[mesh.triangles[layer_cells]].mean(axis=1)
    d_bottom = np.min(np.linalg.norm(centroid[:, None] - bottom[None], axis=2), axis=1)
    d_top = np.min(np.linalg.norm(centroid[:, None] - top[None], axis=2), axis=1)
    assert np.all(d_bottom < d_top)
    # distances to the wall's nodes, not its faces: a little over the thickness at the top
    assert np.all(d_bottom <= geometry.layers.thickness * 1.1)
    assert mc.cell_quality(mesh)["max_angle"].max() <= 140


def _quad_angles(quad):
    """Interior angles (degrees) of a quad given as four corners in order, and whether it is
    strictly convex: a plain reference for the wedge builder's C test."""
    angles, turns = [], []
    for k in range(4):
        before, here, after = quad[k - 1], quad[k], quad[(k + 1) % 4]
        a, b = before - here, after - here
        angles.append(np.degrees(np.arccos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))))
        (ux, uy), (wx, wy) = here - before, after - here
        turns.append(ux * wy - uy * wx)
    return np.array(angles), all(t > 0 for t in turns) or all(t < 0 for t in turns)


def test_wedge_quad_shape_test_matches_a_plain_reference():
    from mesher_core.wedges._quads_cy import face_widths, well_shaped_pairs

    rng = np.random.default_rng(7)
    for closed in (True, False):
        n = 200
        pos = np.cumsum(rng.uniform(0.5, 1.5, size=(n, 2)) * [1, 0.1], axis=0)
        new_pos = pos + rng.normal(scale=[0.6, 1.0], size=(n, 2)) + [0, 1.0]
        go = rng.random(n) < 0.9
        shaped = well_shaped_pairs(pos, new_pos, go, closed, 130.0)
        assert len(shaped) == (n if closed else n - 1)
        for k in range(len(shaped)):
            r = (k + 1) % n
            angles, convex = _quad_angles(np.array([pos[k], pos[r], new_pos[r], new_pos[k]]))
            expected = bool(go[k] and go[r] and convex and angles.max() <= 130.0)
            assert shaped[k] == expected, (k, angles, convex)
        assert 0 < shaped.sum() < len(shaped)      # the random quads hit both outcomes

        ends = np.vstack([pos, pos[:1]]) if closed else pos
        faces = np.linalg.norm(np.diff(ends, axis=0), axis=1)
        if closed:
            expected = np.minimum(faces, np.roll(faces, 1))
        else:
            expected = np.empty(n)
            expected[0], expected[-1] = faces[0], faces[-1]
            expected[1:-1] = np.minimum(faces[1:], faces[:-1])
        np.testing.assert_allclose(face_widths(pos, closed), expected, rtol=1e-15)


def _first_faces_hit_reference(origins, normals, own, segments, points, reach, chunk):
    """The wedge builder's former NumPy ray cast, kept as the reference of its C loop."""
    a, b = points[segments[:, 0]], points[segments[:, 1]]
    lo_seg, hi_seg = np.minimum(a, b), np.maximum(a, b)
    free = np.full(len(origins), np.inf)
    face = np.full(len(origins), -1)
    for start in range(0, len(origins), chunk):
        o, n = origins[start:start + chunk], normals[start:start + chunk]
        lo, hi = o.min(axis=0) - reach, o.max(axis=0) + reach
        near = np.flatnonzero(np.all(hi_seg >= lo, axis=1) & np.all(lo_seg <= hi, axis=1))
        if near.size == 0:
            continue
        e = b[near] - a[near]
        w = a[near][None, :, :] - o[:, None, :]
        denom = n[:, None, 0] * e[None, :, 1] - n[:, None, 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
            u = (w[..., 0] * n[:, None, 1] - w[..., 1] * n[:, None, 0]) / denom
        hit = (np.abs(denom) > 0) & (t > 0) & (u >= 0) & (u <= 1)
        mine = own[start:start + chunk]
        hit &= (segments[near, 0][None, :] != mine[:, None])
        hit &= (segments[near, 1][None, :] != mine[:, None])
        t = np.where(hit, t, np.inf)
        k = np.argmin(t, axis=1)
        best = t[np.arange(len(o)), k]
        free[start:start + chunk] = best
        face[start:start + chunk] = np.where(np.isfinite(best), near[k], -1)
    return free, face


@pytest.mark.parametrize("seed", range(6))
def test_the_wedge_builders_ray_cast_matches_its_numpy_reference(seed):
    """Rays from the nodes of a wavy closed string along rough normals, against its own faces
    and a few random segments (some through the nodes, some parallel to rays): the same
    distances bit for bit and the same first face, ties going to the lower index."""
    from mesher_core.wedges._quads_cy import first_faces_hit

    rng = np.random.default_rng(seed)
    n = 150
    angle = np.sort(rng.uniform(0, 2 * np.pi, n))
    radius = 1 + 0.3 * np.sin(5 * angle)
    string = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    loose = rng.uniform(-1.5, 1.5, size=(40, 2))
    loose[:10] = string[rng.integers(0, n, 10)]          # segments starting at string nodes
    points = np.vstack([string, loose, loose[::-1] + rng.normal(scale=0.2, size=(40, 2))])
    segments = np.vstack([np.column_stack([np.arange(n), (np.arange(n) + 1) % n]),
                          np.column_stack([n + np.arange(40), n + 40 + np.arange(40)])])
    normals = rng.normal(size=(n, 2))
    normals[::7] = [1.0, 0.0]                             # rays parallel to some segments
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    own = np.arange(n)
    for reach, chunk in ((0.3, 16), (5.0, 64), (0.05, 1)):
        free, face = first_faces_hit(string, normals, own, segments, points, reach, chunk)
        want_free, want_face = _first_faces_hit_reference(string, normals, own, segments,
                                                          points, reach, chunk)
        np.testing.assert_array_equal(free, want_free)
        np.testing.assert_array_equal(face, want_face)
        assert 0 < np.count_nonzero(face >= 0) < n or reach == 5.0


def test_wedge_quad_shape_test_refuses_folded_and_flat_quads():
    from mesher_core.wedges._quads_cy import well_shaped_pairs

    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    go = np.ones(2, dtype=bool)
    def shaped(top):
        return bool(well_shaped_pairs(pos, np.array(top, dtype=float), go, False, 130.0)[0])
    assert shaped([[0.0, 0.1], [1.0, 0.1]])                  # a thin rectangle
    assert not shaped([[1.0, 0.1], [0.0, 0.1]])              # crossed (bow tie)
    assert not shaped([[0.0, 0.1], [0.5, 0.0]])              # a corner of 180 degrees
    assert not shaped([[-0.5, 0.1], [1.0, 0.1]])             # the base's left corner is 169
    assert not shaped([[0.0, 0.0], [1.0, 0.1]])              # degenerate: a corner repeated
