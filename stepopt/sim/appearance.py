"""How the simulated objects look to the cameras: textures made at run time.

Stereo matching needs texture: SGBM fills a small uniform object from its
background and measures it 1.5-3 cm too far (docs/perception.md). So

- the bar gets bands along its axis (orange and white, as in the paper's
  experiments), on an OBJ cylinder whose texture u runs along the axis
  (PyBullet's own cylinder maps a texture inconsistently from face to face);
- the ball gets dark blotches of the *same* hue and saturation as its colour
  (texture in brightness only, so the hue-saturation tracker still sees all of it),
  on a finely tessellated OBJ sphere (PyBullet's sphere renders about 2 mm
  inside its radius);

The collision shapes stay PyBullet's exact cylinder and sphere.
- the calibration chessboard is an OBJ quad with explicit texture coordinates
  (PyBullet maps a texture onto a box's faces wrongly), odd x even squares so
  that its corner order is unambiguous, with a white margin (the detector needs it).

Textures and meshes are generated with numpy/OpenCV into a cache directory
(by default under the system's temporary directory) on first use; their file
names carry a hash of the parameters, so a change makes a new file. Nothing
binary is committed.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin
import pybullet as pb
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter

from stepopt.errors import StepoptError
from stepopt.perception.chessboard import ChessboardSpec

CACHE_ENV = "STEPOPT_TEXTURE_CACHE"
"""Environment variable naming the texture cache directory (default: ``<tmp>/stepopt-textures``)."""


class AppearanceError(StepoptError):
    """A texture or mesh cannot be written or loaded (the message names the file)."""


def cache_dir() -> Path:
    """The texture cache directory (created if missing)."""
    d = Path(os.environ.get(CACHE_ENV) or Path(tempfile.gettempdir()) / "stepopt-textures")
    d.mkdir(parents=True, exist_ok=True)
    return d


def _cached(name: str, key: str, suffix: str, write: Callable[[Path], None]) -> Path:
    """Path of ``<cache>/<name>-<hash(key)><suffix>``, written by ``write(tmp_path)`` if missing (atomic rename)."""
    digest = hashlib.sha1(key.encode()).hexdigest()[:12]
    path = cache_dir() / f"{name}-{digest}{suffix}"
    if not path.is_file():
        fd, tmp = tempfile.mkstemp(suffix=suffix, dir=path.parent)
        os.close(fd)
        try:
            write(Path(tmp))
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
    return path


def _write_png(image_rgb: NDArray[np.uint8]) -> Callable[[Path], None]:
    def write(p: Path) -> None:
        if not cv2.imwrite(str(p), cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR)):
            raise AppearanceError(f"cannot write texture {p}")

    return write


def _rgb8(rgba: tuple[float, ...]) -> NDArray[np.uint8]:
    return np.array([round(255.0 * c) for c in rgba[:3]], dtype=np.uint8)


@dataclass(frozen=True)
class BandedTexture:
    """Bands across a bar, alternating ``colour`` and ``other`` (RGBA in [0, 1]), of irregular widths.

    Regular bands are a periodic texture: along a bar lying across the view (parallel to the epipolar
    lines) SGBM then matches a band with its neighbour as well as with itself, and a whole bar comes out
    one period too near. The widths are therefore drawn (seeded) in ``[1 - jitter, 1 + jitter]`` times
    the mean width, so no shift of the pattern matches it.

    Attributes:
        colour: The tracked colour (the bar's).
        other: The colour between (white: no saturation, so the tracker ignores it).
        bands: Number of stripes along the texture's u, i.e. along the bar (even).
        jitter: Relative spread of the stripe widths, in [0, 1).
        seed: Seed of the widths.
        resolution: Texture width [px] (its height is 8 px).
    """

    colour: tuple[float, float, float, float]
    other: tuple[float, float, float, float] = (0.95, 0.95, 0.95, 1.0)
    bands: int = 16
    jitter: float = 0.5
    seed: int = 3
    resolution: int = 1024

    @classmethod
    def for_length(cls, colour: tuple[float, float, float, float], length: float, band: float = 0.125) -> BandedTexture:
        """Bands of about ``band`` [m] on a bar of ``length`` [m] (an even number, at least 2)."""
        n = max(2, 2 * int(round(0.5 * length / band)))
        return cls(colour, bands=n)

    def edges(self) -> NDArray[np.float64]:
        """Stripe boundaries in u, ``(bands + 1,)`` from 0 to 1."""
        w = np.random.default_rng(self.seed).uniform(1.0 - self.jitter, 1.0 + self.jitter, self.bands)
        return np.concatenate([[0.0], np.cumsum(w) / w.sum()])

    def image(self) -> NDArray[np.uint8]:
        """RGB image ``(8, resolution, 3)``: stripe ``k`` (between :meth:`edges` ``k`` and ``k+1``) is ``colour``
        for even ``k``."""
        u = (np.arange(self.resolution) + 0.5) / self.resolution
        stripe = np.searchsorted(self.edges(), u, side="right") - 1
        row = np.where((stripe % 2 == 0)[:, None], _rgb8(self.colour)[None, :], _rgb8(self.other)[None, :])
        return np.ascontiguousarray(np.broadcast_to(row[None, :, :], (8, self.resolution, 3)).astype(np.uint8))

    def path(self) -> Path:
        """The PNG in the cache."""
        return _cached("bands", repr(self), ".png", _write_png(self.image()))


@dataclass(frozen=True)
class BlotchTexture:
    """Random blotches on a uniform colour: ``colour`` and ``dark`` · ``colour`` (same hue and saturation).

    Attributes:
        colour: Base colour (RGBA in [0, 1]).
        dark: Brightness factor of the blotches (in (0, 1)).
        blob_scale: Size of the blotches relative to the texture width.
        fraction: Share of the texture covered by blotches.
        seed: Seed of the random pattern.
        resolution: Texture width [px]; height is half of it.
    """

    colour: tuple[float, float, float, float]
    dark: float = 0.45
    blob_scale: float = 0.025
    fraction: float = 0.45
    seed: int = 7
    resolution: int = 512

    def image(self) -> NDArray[np.uint8]:
        """RGB image ``(resolution/2, resolution, 3)``: smoothed noise thresholded at the ``fraction`` quantile."""
        rng = np.random.default_rng(self.seed)
        H, W = self.resolution // 2, self.resolution
        noise = rng.standard_normal((H, W)).astype(np.float32)
        sigma = max(self.blob_scale * W, 0.5)
        smooth = gaussian_filter(noise, sigma, mode="wrap")  # wraps round the sphere's u seam
        blot = smooth > np.quantile(smooth, 1.0 - self.fraction)
        c = _rgb8(self.colour).astype(float)
        out = np.where(blot[:, :, None], np.round(self.dark * c)[None, None, :], c[None, None, :])
        return out.astype(np.uint8)

    def path(self) -> Path:
        """The PNG in the cache."""
        return _cached("blotches", repr(self), ".png", _write_png(self.image()))


def chessboard_image(board: ChessboardSpec, px_per_square: int = 64) -> NDArray[np.uint8]:
    """RGB image of ``board``: ``squares_x x squares_y`` squares, the top-left one black, inside a white margin.

    Image columns run along the board's x axis, rows along its y axis (top row at y = 0 of the board).
    """
    m = int(round(board.margin / board.square * px_per_square))
    W, H = board.squares_x * px_per_square + 2 * m, board.squares_y * px_per_square + 2 * m
    img = np.full((H, W), 255, dtype=np.uint8)
    jj, ii = np.mgrid[0 : board.squares_y, 0 : board.squares_x]
    squares = np.where((ii + jj) % 2 == 0, 0, 255).astype(np.uint8)  # black where i + j is even
    img[m : H - m, m : W - m] = np.kron(squares, np.ones((px_per_square, px_per_square), dtype=np.uint8))
    return np.repeat(img[:, :, None], 3, axis=2)


def chessboard_files(board: ChessboardSpec, px_per_square: int = 64) -> tuple[Path, Path]:
    """``(obj, png)``: a textured quad of the whole board (margin included) and its texture.

    The quad lies in the board frame's plane z = 0, ``x ∈ [-margin, W - margin]``, ``y ∈ [-margin, H - margin]``
    with ``W, H`` the outer size [m], so the board frame's origin is the outer corner of the first square and
    its inner corners are at :meth:`ChessboardSpec.object_points`. The printed side faces -z (the board
    frame's z points into the board, away from its viewer); the image's top row is at the board's
    ``y = -margin``.
    """
    image = chessboard_image(board, px_per_square)
    png = _cached("chessboard", f"{board!r}/{px_per_square}", ".png", _write_png(image))
    m = board.margin
    x0, x1 = -m, board.squares_x * board.square + m
    y0, y1 = -m, board.squares_y * board.square + m
    # OBJ texture v runs upwards in the image: v = 1 at the image's top row (board y = y0).
    obj_text = (
        f"# chessboard {board!r}\n"
        f"v {x0} {y0} 0\nv {x1} {y0} 0\nv {x1} {y1} 0\nv {x0} {y1} 0\n"
        "vt 0 1\nvt 1 1\nvt 1 0\nvt 0 0\nvn 0 0 -1\n"
        "f 1/1/1 3/3/1 2/2/1\nf 1/1/1 4/4/1 3/3/1\n"
    )

    obj = _cached("chessboard", obj_text, ".obj", _write_text(obj_text))
    return obj, png


def _obj_text(
    V: NDArray[np.float64], UV: NDArray[np.float64], N: NDArray[np.float64], F: NDArray[np.int64], comment: str
) -> str:
    """OBJ text of a mesh whose vertex ``i`` has position, texture coordinate and normal ``i`` (faces 0-based)."""
    lines = [f"# {comment}"]
    lines += [f"v {x:.7g} {y:.7g} {z:.7g}" for x, y, z in V]
    lines += [f"vt {u:.7g} {v:.7g}" for u, v in UV]
    lines += [f"vn {x:.7g} {y:.7g} {z:.7g}" for x, y, z in N]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in tri) for tri in F]
    return "\n".join(lines) + "\n"


def _write_text(text: str) -> Callable[[Path], None]:
    def write(p: Path) -> None:
        p.write_text(text)

    return write


def cylinder_obj(radius: float, length: float, segments: int = 48) -> Path:
    """OBJ of a cylinder along z (centred, like PyBullet's GEOM_CYLINDER) whose texture u runs along the axis.

    The side is ``segments`` flat faces (the inscribed polygon is ``r (1 - cos(π/segments))`` inside the
    radius: 0.06 mm for 48 segments of a 3 cm bar), ``u = z / length + 1/2``, ``v`` = angle / 2π; the end caps
    take the texture at ``u = 0`` and ``u = 1``. (PyBullet's own cylinder maps a texture inconsistently from
    face to face, so bands come out broken and differ between the top and the bottom of the bar.)
    """
    k = np.arange(segments + 1)
    a = 2.0 * np.pi * k / segments
    ca, sa = np.cos(a), np.sin(a)
    V, UV, N, F = [], [], [], []
    for z, u in ((-0.5 * length, 0.0), (0.5 * length, 1.0)):  # side rings
        V += [np.column_stack([radius * ca, radius * sa, np.full_like(a, z)])]
        UV += [np.column_stack([np.full_like(a, u), k / segments])]
        N += [np.column_stack([ca, sa, np.zeros_like(a)])]
    n = segments + 1
    F += [[i, i + 1, n + i + 1] for i in range(segments)] + [[i, n + i + 1, n + i] for i in range(segments)]
    for z, u, sgn in ((-0.5 * length, 0.0, -1.0), (0.5 * length, 1.0, 1.0)):  # caps: centre then rim
        base = sum(len(v) for v in V)
        V += [np.vstack([[0.0, 0.0, z], np.column_stack([radius * ca, radius * sa, np.full_like(a, z)])])]
        UV += [np.column_stack([np.full(n + 1, u), np.full(n + 1, 0.5)])]
        N += [np.tile([0.0, 0.0, sgn], (n + 1, 1))]
        F += [
            [base, base + 1 + i, base + 2 + i] if sgn > 0 else [base, base + 2 + i, base + 1 + i]
            for i in range(segments)
        ]
    text = _obj_text(np.vstack(V), np.vstack(UV), np.vstack(N), np.asarray(F), f"cylinder r={radius} l={length}")
    return _cached("cylinder", text, ".obj", _write_text(text))


def sphere_obj(radius: float, segments: int = 48) -> Path:
    """OBJ of a UV sphere (``segments`` meridians, ``segments/2`` parallels), ``u`` = longitude / 2π, ``v`` =
    latitude; 0.2 mm inside a 5 cm radius at 48 segments (PyBullet's GEOM_SPHERE is about 2 mm inside)."""
    rings = segments // 2
    lon = 2.0 * np.pi * np.arange(segments + 1) / segments
    lat = np.pi * np.arange(rings + 1) / rings - 0.5 * np.pi
    LON, LAT = np.meshgrid(lon, lat)
    Nrm = np.column_stack(
        [(np.cos(LAT) * np.cos(LON)).ravel(), (np.cos(LAT) * np.sin(LON)).ravel(), np.sin(LAT).ravel()]
    )
    UV = np.column_stack([(LON / (2.0 * np.pi)).ravel(), ((LAT + 0.5 * np.pi) / np.pi).ravel()])
    w = segments + 1
    F = []
    for j in range(rings):
        for i in range(segments):
            p, q = j * w + i, (j + 1) * w + i
            F += [[p, p + 1, q + 1], [p, q + 1, q]]
    text = _obj_text(radius * Nrm, UV, Nrm, np.asarray(F), f"sphere r={radius}")
    return _cached("sphere", text, ".obj", _write_text(text))


def _textured_mesh(client: int, obj: Path) -> int:
    vis = pb.createVisualShape(
        pb.GEOM_MESH,
        fileName=str(obj),
        meshScale=[1.0, 1.0, 1.0],
        rgbaColor=(1.0, 1.0, 1.0, 1.0),
        physicsClientId=client,
    )
    if vis < 0:
        raise AppearanceError(f"PyBullet cannot load the mesh {obj}")
    return vis


def bar_visual(client: int, radius: float, length: float) -> int:
    """Visual shape of a textured bar: :func:`cylinder_obj` (apply the texture with :func:`apply_texture`)."""
    return _textured_mesh(client, cylinder_obj(radius, length))


def ball_visual(client: int, radius: float) -> int:
    """Visual shape of a textured ball: :func:`sphere_obj` (apply the texture with :func:`apply_texture`)."""
    return _textured_mesh(client, sphere_obj(radius))


def apply_texture(client: int, body: int, png: Path) -> None:
    """Load ``png`` and put it on the base visual of ``body``."""
    tex = pb.loadTexture(str(png), physicsClientId=client)
    if tex < 0:
        raise AppearanceError(f"PyBullet cannot load the texture {png}")
    pb.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=(1.0, 1.0, 1.0, 1.0), physicsClientId=client)


def create_chessboard(client: int, board: ChessboardSpec, pose: pin.SE3 | None = None) -> int:
    """A visual-only body showing ``board`` (:func:`chessboard_files`), its base frame the board frame."""
    obj, png = chessboard_files(board)
    body = pb.createMultiBody(0.0, -1, _textured_mesh(client, obj), physicsClientId=client)
    apply_texture(client, body, png)
    if pose is not None:
        place_body(client, body, pose)
    return body


def place_body(client: int, body: int, pose: pin.SE3) -> None:
    """Put a body's base frame at ``pose`` (world)."""
    xyzquat = pin.SE3ToXYZQUAT(pose)
    pb.resetBasePositionAndOrientation(body, xyzquat[:3].tolist(), xyzquat[3:].tolist(), physicsClientId=client)


class HandChessboard:
    """A chessboard held by a hand link: a visual-only body put at ``T_world_hand · T_hand_board`` on demand.

    The board has no mass and no collision; :meth:`follow` moves it to the hand's current link state
    (call it before every render). ``T_hand_board`` is the truth the calibration never sees.

    Args:
        client: PyBullet client.
        body: The robot's body id.
        hand_link: PyBullet link index of the hand.
        board: The board's geometry.
        T_hand_board: Placement of the board frame in the hand link frame.
    """

    def __init__(self, client: int, body: int, hand_link: int, board: ChessboardSpec, T_hand_board: pin.SE3) -> None:
        self.client, self.robot_body, self.hand_link = client, body, hand_link
        self.board, self.T_hand_board = board, T_hand_board
        self.body = create_chessboard(client, board)
        self.follow()

    def hand_pose(self) -> pin.SE3:
        """World pose of the hand link (PyBullet link state)."""
        s = pb.getLinkState(self.robot_body, self.hand_link, computeForwardKinematics=True, physicsClientId=self.client)
        return pin.XYZQUATToSE3(np.array([*s[4], *s[5]]))

    def pose(self) -> pin.SE3:
        """World pose of the board frame now: ``T_world_hand · T_hand_board``."""
        return self.hand_pose() * self.T_hand_board

    def follow(self) -> None:
        """Move the board to the hand's current pose."""
        place_body(self.client, self.body, self.pose())

    def remove(self) -> None:
        """Remove the board's body from the world."""
        pb.removeBody(self.body, physicsClientId=self.client)
