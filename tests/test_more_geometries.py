"""Geometries beyond the shared set, made here: the mesher must not be tuned to the examples.

Blunt bodies (a cylinder, one with a wake whose faces are four times its wall's, a square), bodies closer than twice the layer thickness, a cambered
aerofoil with an open (blunt) trailing edge, a two-element high-lift pair with a narrow gap and
a nested island, each isotropic and stretched: every mesh conforms and no cell is worse than
the largest angles asked of the shared stretched cases.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import mesher_core as mc
from test_frod import assert_conforming


def circle(cx: float, cy: float, r: float, n: int) -> list[list[float]]:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)]).tolist()


def square(cx: float, cy: float, half: float, per_side: int) -> list[list[float]]:
    s = np.linspace(-half, half, per_side, endpoint=False)
    sides = [np.column_stack([s, np.full_like(s, -half)]),
             np.column_stack([np.full_like(s, half), s]),
             np.column_stack([-s, np.full_like(s, half)]),
             np.column_stack([np.full_like(s, -half), -s])]
    return (np.concatenate(sides) + [cx, cy]).tolist()


def naca4(n: int, thickness: float, camber: float = 0.0, chord: float = 1.0,
          at: tuple[float, float] = (0.0, 0.0), angle: float = 0.0) -> list[list[float]]:
    """A NACA 4-digit section with its open (blunt) trailing edge, cosine-clustered."""
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
    yt = 5 * thickness * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
                          - 0.1036 * x**4)
    p = 0.4
    yc = (np.where(x < p, camber / p**2 * (2 * p * x - x**2),
                   camber / (1 - p)**2 * ((1 - 2 * p) + 2 * p * x - x**2)) if camber else 0 * x)
    upper = np.column_stack([x, yc + yt])[::-1]
    lower = np.column_stack([x, yc - yt])[1:-1]
    c, s = math.cos(angle), math.sin(angle)
    pts = np.concatenate([upper, lower]) * chord @ np.array([[c, -s], [s, c]]).T + at
    return pts.tolist()


def blunt_naca4(n: int, thickness: float, camber: float, angle: float) -> list[list[float]]:
    """A NACA 4-digit section with its open trailing edge: a blunt base of two faces, whose
    middle node starts the wake (see :func:`wake_from`)."""
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
    yt = 5 * thickness * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
                          - 0.1015 * x**4)
    p = 0.4
    yc = np.where(x < p, camber / p**2 * (2 * p * x - x**2),
                  camber / (1 - p)**2 * ((1 - 2 * p) + 2 * p * x - x**2))
    points = np.concatenate([[[1.0, yc[-1]]], np.column_stack([x, yc + yt])[::-1],
                             np.column_stack([x, yc - yt])[1:]])
    c, s = math.cos(angle), math.sin(angle)
    return (points @ np.array([[c, -s], [s, c]]).T).tolist()


def wake_from(start, first: float, ratio: float = 1.08, length: float = 3.0) -> dict:
    """A straight wake along +x from ``start``: faces growing from ``first`` by ``ratio``."""
    xs, face = [0.0], first
    while xs[-1] < length:
        xs.append(xs[-1] + face)
        face = min(face * ratio, 0.1)
    return {"name": "wake", "kind": "wake", "points": [[start[0] + x, start[1]] for x in xs]}


def far(points) -> dict:
    return {"name": "farfield", "kind": "farfield", "points": points}


def wall(name: str, points) -> dict:
    return {"name": name, "kind": "wall", "points": points}


CASES = {
    "cylinder": {"curves": [far(circle(0, 0, 15, 80)), wall("cylinder", circle(0, 0, 0.5, 160))],
                 "layers": {"thickness": 0.1, "max_aspect_ratio": 100}},
    "cylinder-with-wake": {"curves": [far(circle(0, 0, 15, 80)),
                                      wall("cylinder", circle(0, 0, 0.5, 160)),
                                      {"name": "wake", "kind": "wake",
                                       "points": [[0.5 + x, 0.0] for x in np.linspace(0, 3, 40)]}],
                           "layers": {"thickness": 0.05, "max_aspect_ratio": 100}},
    "square": {"curves": [far(circle(0, 0, 15, 80)), wall("box", square(0, 0, 0.5, 40))],
               "layers": {"thickness": 0.05, "max_aspect_ratio": 200}},
    "touching-cylinders": {"curves": [far(circle(0, 0, 15, 80)),
                                      wall("left", circle(-0.52, 0, 0.5, 160)),
                                      wall("right", circle(0.52, 0, 0.5, 160))],
                           "layers": {"thickness": 0.1, "max_aspect_ratio": 50}},
    "naca4412": {"curves": [far(circle(0.5, 0, 20, 100)),
                            wall("wing", naca4(200, 0.12, camber=0.04, angle=-0.1))],
                 "layers": {"thickness": 0.05, "max_aspect_ratio": 500}},
    "main-and-flap": {"curves": [far(circle(0.5, 0, 20, 100)), wall("main", naca4(200, 0.12)),
                                 wall("flap", naca4(100, 0.08, chord=0.3, at=(0.98, -0.05),
                                                    angle=-0.35))],
                      "layers": {"thickness": 0.03, "max_aspect_ratio": 100},
                      "disconnect": [["main", "flap"]]},
    # A sharp trailing edge whose wake starts with faces 8x its own: the background's slivers
    # there once inflated h, the edge's last face never took a node and ended under a needle.
    "sharp-edge-coarser-wake": {"curves": [far(circle(0.5, 0, 20, 80)),
                                           wall("wing", naca4(100, 0.12, camber=0.02)),
                                           wake_from(naca4(100, 0.12, camber=0.02)[0], 0.002)],
                                "layers": {"thickness": 0.05, "max_aspect_ratio": 300}},
    # A blunt base with the wake leaving its middle at 8 degrees: the rows from the base and
    # the wake meet in concave corners, where quads once folded to 170-178 degrees.
    "blunt-base-mid-wake": {"curves": [far(circle(0.5, 0, 20, 80)),
                                       wall("wing", blunt_naca4(100, 0.12, 0.02,
                                                                -math.radians(8))),
                                       wake_from(blunt_naca4(100, 0.12, 0.02,
                                                             -math.radians(8))[0], 0.002)],
                            "layers": {"thickness": 0.05, "max_aspect_ratio": 300}},
    "island-in-a-ring": {"curves": [far(circle(0, 0, 10, 120)), wall("ring", circle(0, 0, 3, 200)),
                                    wall("island", circle(0, 0, 1, 100))],
                         "layers": {"thickness": 0.1, "max_aspect_ratio": 20}},
}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    document = dict(CASES[request.param], format="frod.geometry/1")
    return request.param, document


@pytest.mark.parametrize("stretched", [False, True], ids=["euler", "ns"])
def test_meshes_conform_and_keep_their_angles(case, stretched):
    name, document = case
    if not stretched:
        document = {k: v for k, v in document.items() if k != "layers"}
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    cells = mc.cell_quality(mesh)
    assert cells["max_angle"].max() <= 140.0, name
    if stretched:
        assert (mesh.cell_data["layer"] >= 0).any()
    else:
        assert cells["min_angle"].min() >= 10.0, name
        certificate = mc.quality(mesh, geometry.tolerance)["certificate"]
        assert certificate["gamma_holds"], certificate["gamma_violations"]


def test_a_coarse_polygon_keeps_its_single_layer():
    """A regular hexagon, one face a side, with layers that need one row (K = 1): its turns
    of exactly 60 degrees (as rounding gives them) do not split the string, and the single
    row is not reopened away, so the wall keeps its layer."""
    hexagon = [[0.5 * math.cos(-k * math.pi / 3), 0.5 * math.sin(-k * math.pi / 3)]
               for k in range(6)]
    geometry = mc.load_geometry({"format": "frod.geometry/1",
                                 "curves": [far(circle(0, 0, 10, 8)), wall("hex", hexagon)],
                                 "layers": {"thickness": 0.1, "max_aspect_ratio": 10}})
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    layer = mesh.cell_data["layer"]
    assert (layer == 0).sum() == 12  # one quad, two wedges, on each of the six faces
    assert mc.cell_quality(mesh)["max_angle"].max() <= 130.0


# Made-up geometries kept from a robustness sweep (tests/data/geometries), with the bounds
# they now meet and what they reached before the fixes named.
SWEEP_CASES = {
    # flap under the main element with gaps of 0.004-0.011: a new node that saw the main
    # element's trailing-edge face under a flat angle (143.5 degrees); 131.1, and 125.8 since
    # boundary nodes keep their own spacing and no node may see a boundary face over 120
    "three-element-tight": (140.0, 10.0),
    # 15 degrees of incidence, open trailing edge with a corner, wake: 143.4
    "naca0021-a15-open-wake-corner": (140.0, 10.0),
    # a 100x jump of boundary spacing along one body: 172 degrees, min 0.68; then 155.7 and
    # 7.8; 142.4 and 1.9 (the first coarse face's cell at the jump is a sliver); 131.0 since
    # a corner of a flat cell goes where that leaves its neighbours' cells better
    "varying-spacing-abrupt": (140.0, 1.5),
    # sharp trailing edge whose wake starts with faces 8x its own: a 2-degree needle
    "naca2412-a0-closed-wake": (140.0, 10.0),
    # with layers (the min angle is the layer cells'): two rounded squares 0.002 apart,
    # layers 0.05 thick: wedge quads in the gap whose diagonals the triangulation joined
    # across to the other layer left flat cells (176.3 degrees, 24 cells over 150)
    "two-squares-gap-ns": (130.0, 0.0),
    # two cylinders 0.002 apart (with disconnect): the same, 168.0
    "two-circles-gap-ns": (130.0, 0.0),
    # a flap 0.001 under a main element whose faces there are 0.005 long (layers 0.05, AR
    # 100): the flap's layer filled half the gap and left 157-degree cells on the main's
    # faces; layers now leave 0.4 of the face across free (141.3, as without layers)
    "flap-gap-0.001-ns": (145.0, 0.0),
    # slat, main and flap with gaps of 0.002: the same, 157.4 -> 137.7
    "three-element-gap-0.002-ns": (140.0, 0.0),
    # a flap 0.005 under the main element: a reopened outermost wedge node flipped to the
    # flap's layer across the slot and stood inside a triangle of three nodes (146.9); such
    # spikes are removed, 136.4; corners of flat cells too, 121.0
    "flap-slot-0.005-ns": (130.0, 0.0),
    # slat, main and a flap deflected 30 degrees, gaps 0.01, layers 0.03 thick at AR 1000: a
    # flat cell at the edge of the main's lower-surface layer above the flap nose, its
    # corners all layer nodes (144.2); removing one of them where that helps: 134.8
    "three-element-flap30-gap0.01-ar1000": (138.0, 0.0),
    # four elements 0.01 apart, layers at AR 10: flat cells in the slots between the layers'
    # outermost wedges (140.0); 129.8
    "four-element-gap0.01-ns": (135.0, 0.0),
    # NACA0012 of 800 points with a wake, layers at AR 1000 (175k triangles): where the wall's
    # layer and the wake's meet at the sharp trailing edge, a top node of the reopened
    # outermost row sat just under the line of its neighbours (144.3 degrees); smoothing
    # moves such nodes too now: 126.5
    "naca0012-wake-ar1000-fine-te": (130.0, 0.0),
    # Sweep 8 (40 new geometries): cells of 120-129 degrees that no relief move or smoothing
    # reached, now lose a corner where no cell around its neighbours gets worse.
    # A channel with a backward step (walls chained to inlet and outlet): 123.8 -> 104.3
    "channel-backward-step": (115.0, 10.0),
    # a square whose faces alternate 20x in length: 120.2 -> 110.4 (min 4.2 at the jumps)
    "square-alternating-x20": (115.0, 3.0),
    # a channel with a Gaussian bump on both walls, layers at AR 10: 126.7 -> 106.2
    "channel-gauss-bump-walls-ns": (115.0, 0.0),
    # an RAE 2822-like supercritical aerofoil without layers: the background's slivers fanning
    # out from the sharp trailing edge carried its spacing (faces of 1.6e-5) along the concave
    # lower surface, and the cells on its faces (1e-4), 4 times finer, came out at 139.0
    # degrees; a node off each such face now carries the face's length: 119.5
    "rae2822-like-sharp-te": (125.0, 10.0),
    # a 24-face cylinder with layers 0.15 thick: fronts stalled after one row (468 triangles,
    # the initial needles out to the far field, isotropic min angle 0.66)
    "coarse-cylinder-ns": (130.0, 1.0),
    # One coarse face between fine ones, never split: the background lowered the spacing of
    # its end nodes to their fine neighbours' (the gradient limit), the fronts ran along the
    # face and left a fan of flat cells on it. Boundary nodes keep their own spacing now, and
    # no new node may see a boundary face under more than 120 degrees (150 before).
    # A plate's blunt base, one face 25x its neighbours: 164.2 -> 132.0
    "blunt-base": (140.0, 10.0),
    # a D-shaped body whose flat back is one face, 40x the arc's: 166.1 -> 134.1 (min 2.6 -> 2.9)
    "d-shape-flat-back": (140.0, 2.5),
    # an ellipse with 25 of its 200 faces merged into one: 169.3 -> 123.8
    "ellipse-one-long-face": (130.0, 4.0),
    # a 20-degree wedge with a blunt base: 157.9 -> 120.1
    "wedge-blunt-base": (130.0, 10.0),
}


@pytest.mark.parametrize("name", sorted(SWEEP_CASES))
def test_sweep_geometries_keep_their_angles(name):
    max_angle, min_angle = SWEEP_CASES[name]
    path = Path(__file__).parent / "data" / "geometries" / f"{name}.json"
    geometry = mc.load_geometry(json.loads(path.read_text()))
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    cells = mc.cell_quality(mesh)
    assert cells["max_angle"].max() <= max_angle
    assert cells["min_angle"].min() >= min_angle


@pytest.mark.parametrize("faces, thickness", [(12, 0.3), (24, 0.15), (24, 0.3), (36, 0.05)])
def test_fronts_fill_the_domain_beyond_a_coarse_body_with_layers(faces, thickness):
    """A cylinder of a few dozen faces with layers: the fronts from the layer's edge stalled
    after a few rows behind cells a little too large for another node, and the rest of the
    domain kept the initial triangulation's needles (isotropic min angle 0.5-1 degrees, a
    seventh of the isotropic mesh's triangles). Stalled fronts are restarted now."""
    body = circle(0, 0, 0.5, faces)[::-1]          # clockwise: the fluid is outside
    document = {"format": "frod.geometry/1", "curves": [far(circle(0, 0, 20, 60)),
                                                        wall("body", body)],
                "layers": {"thickness": thickness, "max_aspect_ratio": 10}}
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    assert mesh.info["restarts"] >= 1
    isotropic = mc.generate(mc.load_geometry({**document, "layers": None}))
    assert mesh.n_triangles > 0.5 * isotropic.n_triangles
    cells = mc.cell_quality(mesh)
    outside = mesh.cell_data["layer"] < 0
    assert cells["min_angle"][outside].min() >= 10.0
    assert cells["max_angle"].max() <= 130.0
    # no needle reaches out to the far field: every isotropic cell is a few spacings at most
    p = mesh.points[mesh.triangles[outside]]
    longest = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).max(axis=1)
    radius = np.linalg.norm(p.mean(axis=1), axis=1)
    assert np.all(longest <= 0.25 + 0.5 * radius)


def test_a_body_too_coarse_for_layers_is_named_in_the_report():
    """A square of four faces with layers: every node is a convex corner, where the method
    reverts to isotropy, so no layer grows; the report says so instead of passing the mesh off
    as a layered one. A finer square beside it keeps its layer."""
    document = {"format": "frod.geometry/1",
                "curves": [far(circle(0, 0, 20, 40)),
                           wall("coarse", square(-2, 0, 0.5, 1)[::-1]),
                           wall("fine", square(2, 0, 0.5, 8)[::-1])],
                "layers": {"thickness": 0.05, "max_aspect_ratio": 10}}
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    layers = mc.quality(mesh)["layers"]
    assert layers["curves_without_layer"] == ["coarse"]
    assert layers["cells"] > 0


def test_fronts_that_met_are_not_restarted(shared_dir):
    """Where the fronts met everywhere, no triangle is left that they never reached: the
    restart rows stay out of the meshes they would only disturb."""
    for name in ("naca0012-euler", "three-element-ns", "naca0012-wake-ns"):
        mesh = mc.generate(mc.load_geometry(shared_dir / "geometries" / f"{name}.json"))
        assert mesh.info["restarts"] == 0, name


def test_a_concave_lower_surface_leaves_no_strip_of_fine_cells_under_it():
    """NACA 6409's lower surface is concave. The background triangulation joined its leading and
    trailing edges across the pocket under it, and ``h`` interpolated along that edge kept
    their fine spacing all the way: a strip of cells of the trailing edge's size ran under the
    whole lower surface (42,616 triangles; 26,676 since long background edges get a node in the
    middle). Cells as far below the lower surface as above the upper one are now about the
    same size; they were 10 times smaller."""
    path = Path(__file__).parent / "data" / "geometries" / "naca6409-concave-lower.json"
    document = json.loads(path.read_text())
    document.pop("layers")
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    foil = geometry.curve("aerofoil").points
    leading = int(np.argmin(foil[:, 0]))
    first_side = np.arange(len(foil)) <= leading
    upper = first_side if foil[first_side, 1].mean() > foil[~first_side, 1].mean() else \
        ~first_side
    corners = mesh.points[mesh.triangles]
    centroid = corners.mean(axis=1)
    distance = np.hypot(centroid[:, None, 0] - foil[None, :, 0],
                        centroid[:, None, 1] - foil[None, :, 1])
    nearest, distance = distance.argmin(axis=1), distance.min(axis=1)
    edge1, edge2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    area = 0.5 * np.abs(edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0])
    band = (centroid[:, 0] > 0.3) & (centroid[:, 0] < 0.7) & (distance > 0.02) & \
        (distance < 0.06)
    above = np.median(area[band & upper[nearest]])
    below = np.median(area[band & ~upper[nearest]])
    assert 0.5 < above / below < 2.0, (above, below)
    assert mesh.n_triangles < 32000


def test_elements_of_a_high_lift_set_need_no_disconnect_to_keep_their_fine_spacing_home():
    """Slat, main element and flap with no ``disconnect``: background edges between the
    elements' fine leading and trailing edges carried their spacing across the gaps, 148,168
    triangles against 27,658 with ``disconnect``; 37,888 now, as the long edges get nodes."""
    path = Path(__file__).parent / "data" / "geometries" / "three-element-no-disconnect.json"
    document = json.loads(path.read_text())
    plain = mc.generate(mc.load_geometry(document))
    separated = mc.generate(mc.load_geometry(
        {**document, "disconnect": [["slat", "main"], ["main", "flap"]]}))
    assert plain.n_triangles < 1.6 * separated.n_triangles


def test_a_node_joined_to_only_three_others_is_removed_when_that_is_better():
    from mesher_core.frontal import remove_spikes
    from mesher_core.kernel._cdt_cy import Triangulation

    tri = Triangulation()
    # an equilateral triangle with a node near one corner (cells up to ~170 degrees there),
    # and one with a node at its centroid (three 120-degree corners): both go, each leaving a
    # 60-degree triangle
    corners = [[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(0.75)]]
    tri.insert_points(corners + [[0.02, 0.015]])
    assert remove_spikes(tri, tri.triangles(), first_free=3) == 1
    assert tri.triangles().shape == (1, 3)
    tri = Triangulation()
    tri.insert_points(corners + [[0.5, math.sqrt(0.75) / 3]])
    assert remove_spikes(tri, tri.triangles(), first_free=4) == 0  # below first_free: stays
    assert remove_spikes(tri, tri.triangles(), first_free=3) == 1


def joukowski(points: int, clustering: float) -> list[list[float]]:
    """A cambered Joukowski aerofoil (a cusp at the trailing edge), chord 1, clockwise, its
    circle angle blended from uniform (0) to cosine-clustered at the cusp (1); the map squares
    the angle again there, so at 1 neighbouring faces at the cusp differ up to 15 times."""
    s = np.arange(points) / points
    angle = clustering * np.pi * (1 - np.cos(np.pi * s)) + (1 - clustering) * 2 * np.pi * s
    centre = complex(-0.1, 0.05)
    zeta = centre + abs(1 - centre) * np.exp(1j * (angle + np.angle(1 - centre)))
    z = zeta + 1 / zeta
    z = (z - z.real.min()) / (z.real.max() - z.real.min())
    return [[float(p.real), float(p.imag)] for p in z[::-1]]


@pytest.mark.parametrize("clustering, bound", [(0.0, 110.0), (0.5, 110.0), (0.75, 110.0),
                                               (1.0, 130.0)])
def test_a_cusped_trailing_edge_has_no_flat_cells_along_its_tail(clustering, bound):
    """Along a cusp's thin tail the background's triangles fan out from the cusp over the faces
    beside it, and the spacing they interpolate there is the cusp's: the cells on those faces,
    three times finer than the faces, came out at 120-133 degrees (Triangle pq30YY: 119.5), and
    at 148-154 with the strongest clustering. The node that carries a face's own length off
    the face now goes where the fluid reaches, looked up along the face's normal through the
    background triangulation, not half way to the third corner of the face's own (sliver)
    triangle: 101.7-104.8, and 123.5 at the strongest clustering."""
    document = {"format": "frod.geometry/1",
                "curves": [far(circle(0.5, 0, 15, 64)), wall("aerofoil",
                                                           joukowski(300, clustering))]}
    geometry = mc.load_geometry(document)
    mesh = mc.generate(geometry)
    assert_conforming(mesh, geometry)
    cells = mc.cell_quality(mesh)
    assert cells["max_angle"].max() <= bound
    assert cells["min_angle"].min() >= 5.0
