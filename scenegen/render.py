"""The pyrender / OSMesa adapter: the only module that touches OpenGL.

:class:`Renderer` keeps one off-screen context and a cache of uploaded tiles; each
frame holds exactly the tiles its view needs, so the result does not depend on which
frames were rendered before. Output per frame: 8-bit RGB and **z-depth** (distance
along the optical axis, m, float32; ``inf`` where no surface was hit).
"""

from __future__ import annotations

import ctypes.util
import dataclasses
import os
from collections import OrderedDict

import numpy as np

from .errors import RenderError
from .geometry.axes import gl_pose_from_cv
from .geometry.camera import Camera
from .scene import SceneModel
from .world.masks import code_of
from .world.objects import MeshPart

_GL = None


def _import_pyrender():
    """Import pyrender on OSMesa, or raise a one-line :class:`RenderError` saying what to install."""
    global _GL
    if _GL is not None:
        return _GL
    if os.environ.get("PYOPENGL_PLATFORM", "osmesa") != "osmesa":
        raise RenderError(f"PYOPENGL_PLATFORM={os.environ['PYOPENGL_PLATFORM']}: expected osmesa (or unset)")
    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    if ctypes.util.find_library("OSMesa") is None:
        raise RenderError("libOSMesa not found: install Debian's libosmesa6 (apt-get install libosmesa6)")
    try:
        from OpenGL import osmesa
    except Exception as e:  # pragma: no cover - depends on the machine
        raise RenderError(f"PyOpenGL cannot load OSMesa ({e}); install libosmesa6 and PyOpenGL==3.1.10") from None
    if not hasattr(osmesa, "OSMesaCreateContextAttribs"):
        import OpenGL

        raise RenderError(
            f"PyOpenGL {OpenGL.__version__} lacks OSMesaCreateContextAttribs: pip install --no-deps PyOpenGL==3.1.10"
        )
    _stable_context_keys()
    import pyrender

    _GL = pyrender
    return pyrender


def _stable_context_keys():
    """PyOpenGL 3.1.10 returns a new ctypes pointer object for the current OSMesa context
    on every ``getContext()`` call, and both PyOpenGL's per-context storage and pyrender's
    shader cache key on it: every draw of every frame then compiles a new shader program
    (about 1 MB each, never freed, and slow). Key contexts by their address instead."""
    import ctypes

    import OpenGL.contextdata as cd

    if getattr(cd.getContext, "_uavbench", False):
        return
    original = cd.getContext

    def getContext(context=None):  # noqa: N802 - PyOpenGL's name
        c = original(context)
        try:
            return ctypes.cast(c, ctypes.c_void_p).value or c
        except (TypeError, ctypes.ArgumentError):
            return c

    getContext._uavbench = True
    cd.getContext = getContext


class _DrawOrder(set):
    """The scene's mesh nodes, iterated by mesh name. pyrender draws them in the order it
    iterates this set (it sorts by the distance of each node's pose, the same for all of
    ours: the vertices are in w); a plain set iterates in memory-address order, so where two
    surfaces meet at the same depth (tile borders, crowns touching) a few pixels per frame
    depended on what the worker had drawn before (seen: 10-17 pixels of 12 million, up to
    39 DN, between two renders of paper-b-figure8-short). By name, a frame's pixels depend
    on the frame only (every part's name is unique: ``terrain_I_J``, ``trees_I_J``, ...)."""

    def __iter__(self):
        return iter(sorted(set.__iter__(self), key=lambda n: n.mesh.name or ""))


class Renderer:
    """Off-screen renderer of a :class:`SceneModel` through an undistorted pinhole camera."""

    def __init__(
        self, scene: SceneModel, cam: Camera, znear_m: float, zfar_m: float, max_range_m: float, cache_tiles: int = 48
    ):
        if cam.has_distortion:
            raise ValueError("cam: the renderer takes an undistorted camera; remap afterwards")
        pr = _import_pyrender()
        self._pr = pr
        self.model = scene
        self.cam = cam
        self.max_range_m = max_range_m
        self.near_m = znear_m  # no surface is drawn nearer (m)
        self._window_size, self._window_synced = None, False  # window(): the context's size; scene uploaded
        self._scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
        self._scene._mesh_nodes = _DrawOrder()
        # pyrender's cx, cy put the top-left pixel's corner at 0: OpenCV centre + 0.5
        self._camera = pr.IntrinsicsCamera(
            cam.f_px, cam.f_px, cam.cx_px + 0.5, cam.cy_px + 0.5, znear=znear_m, zfar=zfar_m
        )
        self._cam_node = self._scene.add(self._camera, pose=np.eye(4))
        try:
            self._r = pr.OffscreenRenderer(cam.width_px, cam.height_px)
        except Exception as e:
            raise RenderError(f"cannot create an OSMesa context: {e}") from e
        self._shared = {}
        self._cache: OrderedDict = OrderedDict()
        self._cache_tiles = cache_tiles
        self._in_scene: dict = {}
        self._moving: dict = {}  # tile -> [(index in its meshes, part, texture)] of parts that move
        self._dynamic: list = []  # nodes of this exposure's cars
        for part in scene.marker_parts:
            self._scene.add(self._mesh(part, scene.textures[part.texture]))

    def _texture(self, key, image, repeat):
        pr = self._pr
        from OpenGL.GL import GL_CLAMP_TO_EDGE, GL_LINEAR, GL_LINEAR_MIPMAP_LINEAR, GL_REPEAT

        wrap = GL_REPEAT if repeat else GL_CLAMP_TO_EDGE
        sampler = pr.Sampler(magFilter=GL_LINEAR, minFilter=GL_LINEAR_MIPMAP_LINEAR, wrapS=wrap, wrapT=wrap)
        return pr.Texture(name=key, source=image, source_channels="RGB", sampler=sampler)

    def _material(self, part: MeshPart, image):
        key = (part.texture, part.repeat)
        if key in self._shared:
            return self._shared[key]
        mat = self._pr.MetallicRoughnessMaterial(
            baseColorTexture=self._texture(part.texture, image, part.repeat),
            baseColorFactor=np.ones(4),
            metallicFactor=0.0,
            roughnessFactor=1.0,
        )
        if not part.texture.startswith("tile_"):
            self._shared[key] = mat
        return mat

    def _mesh(self, part: MeshPart, image):
        pr = self._pr
        colors = None
        if part.colors is not None:
            colors = np.column_stack([part.colors, np.ones(len(part.colors))]).astype(np.float32)
        prim = pr.Primitive(
            positions=part.vertices.astype(np.float32),
            texcoord_0=part.uv.astype(np.float32),
            color_0=colors,
            indices=part.faces.astype(np.uint32),
            material=self._material(part, image),
        )
        return pr.Mesh([prim], name=part.name)

    def _tile_meshes(self, ij, need):
        """The meshes of tile ij, built on first use; least recently used tiles that this
        view does not need are dropped beyond ``cache_tiles`` (never the needed ones)."""
        if ij in self._cache:
            self._cache.move_to_end(ij)
            return self._cache[ij]
        parts, tex = self.model.tile_parts(*ij)
        images = [tex if p.texture.startswith("tile_") else self.model.textures[p.texture] for p in parts]
        meshes = [self._mesh(p, im) for p, im in zip(parts, images)]
        moving = [(k, p, im) for k, (p, im) in enumerate(zip(parts, images)) if p.motion is not None]
        if moving:
            self._moving[ij] = moving
        self._cache[ij] = meshes
        for old in [k for k in self._cache if k not in need][: max(0, len(self._cache) - self._cache_tiles)]:
            del self._cache[old]
            self._moving.pop(old, None)
            for node in self._in_scene.pop(old, []):
                self._scene.remove_node(node)
        return meshes

    def _move(self, ij, t_s: float | None) -> None:
        """Put tile ij's moving parts (swaying crowns, :mod:`scenegen.world.wind`) where they are at
        ``t_s`` (None: at rest): new vertex buffers, the same materials."""
        for k, part, image in self._moving.get(ij, ()):
            v = part.vertices if t_s is None else part.motion.vertices_at(part.vertices, t_s)
            moved = dataclasses.replace(part, vertices=v)
            mesh = self._mesh(moved, image)
            self._cache[ij][k] = mesh
            if ij in self._in_scene:
                self._scene.remove_node(self._in_scene[ij][k])
                self._in_scene[ij][k] = self._scene.add(mesh)

    def render(self, C_wc, pos_w, t_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """RGB uint8 (h, w, 3) and z-depth float32 (h, w) (m, inf = nothing) of a view.

        ``C_wc`` (3, 3): OpenCV camera to w; ``pos_w`` (3,): projection centre (m); ``t_s``: the
        exposure's time, where the world moves (None: the crowns at rest and no cars).
        """
        need = self.model.tiles_in_view(self.cam, C_wc, pos_w, self.max_range_m)
        self._hold(need, t_s)
        self._scene.set_pose(self._cam_node, gl_pose_from_cv(C_wc, pos_w))
        self._r.viewport_width, self._r.viewport_height = self.cam.width_px, self.cam.height_px  # after window()
        color, depth = self._r.render(self._scene, flags=self._pr.RenderFlags.FLAT)
        depth = np.where(depth > 0, depth, np.inf).astype(np.float32)
        return np.ascontiguousarray(color[..., :3]), depth

    def hold(self, poses, t_s: float | None) -> None:
        """Put in the scene the tiles that the views from ``poses`` (``(C_wc, pos_w)`` pairs) need
        (the views of :meth:`window` between them), the world as it is at ``t_s`` (None: at rest)."""
        view = self.model.tiles_in_view
        need = sorted({ij for C_wc, pos_w in poses for ij in view(self.cam, C_wc, pos_w, self.max_range_m)})
        self._hold(need, t_s)

    def window(self, C_wc, pos_w, x0: int, y0: int, w: int, h: int, labels: bool = False):
        """RGB uint8 (h, w, 3), z-depth float32 (h, w) and, with ``labels``, the cause codes (uint8)
        of the pixels ``[y0, y0 + h) x [x0, x0 + w)`` of the view from ``C_wc``, ``pos_w`` (the
        scene as :meth:`hold` left it). Only the meshes whose bounds project within 4 pixels of
        the window are drawn (a mesh with a corner behind the camera always is): the same pixels
        as the whole view's, at a cost that falls with the window's size."""
        cam, r = self._camera, self._r
        cx, cy = cam.cx, cam.cy
        nodes = list(self._scene.mesh_nodes)  # in draw order (_DrawOrder)
        near = self._near_window(nodes, C_wc, pos_w, x0, y0, w, h, 4.0)
        # the nodes pyrender would draw, in its order (a stable sort of ours by distance, every pose
        # the identity; opaque before transparent), the others not even visited
        drawn = [n for n, keep in zip(nodes, near) if keep and not n.mesh.is_transparent]
        drawn += [n for n, keep in zip(nodes, near) if keep and n.mesh.is_transparent]
        # OSMesa has no resizable framebuffers: pyrender makes a new context for a new size, so
        # keep the windows of a frame one size (scenegen.camera.shutter)
        r.viewport_width, r.viewport_height = int(w), int(h)
        inner = r._renderer if (r.viewport_width, r.viewport_height) == self._window_size else None
        try:
            cam.cx, cam.cy = cx - x0, cy - y0
            if inner is not None:
                inner._sorted_mesh_nodes = lambda scene: drawn
                if self._window_synced:  # the scene as the last window left it: nothing to upload
                    inner._update_context = lambda scene, flags: None
            self._scene.set_pose(self._cam_node, gl_pose_from_cv(C_wc, pos_w))
            color, depth = r.render(self._scene, flags=self._pr.RenderFlags.FLAT)
            lab = self.labels(drawn) if labels else None
        finally:
            if inner is not None:
                inner.__dict__.pop("_sorted_mesh_nodes", None)
                inner.__dict__.pop("_update_context", None)
            cam.cx, cam.cy = cx, cy
        self._window_size, self._window_synced = (r.viewport_width, r.viewport_height), inner is not None
        depth = np.where(depth > 0, depth, np.inf).astype(np.float32)
        return np.ascontiguousarray(color[..., :3]), depth, lab

    def _near_window(self, nodes, C_wc, pos_w, x0, y0, w, h, margin_px: float) -> np.ndarray:
        """Whether each node's axis-aligned bounds may project within ``margin_px`` of the window."""
        if not nodes:
            return np.zeros(0, bool)
        for n in nodes:  # pyrender's Mesh.bounds uses np.infty (gone in NumPy 2): set its cache
            if n.mesh._bounds is None:
                pos = np.concatenate([p.positions for p in n.mesh.primitives])
                n.mesh._bounds = np.stack([pos.min(axis=0), pos.max(axis=0)]).astype(float)
        b = np.stack([n.mesh._bounds for n in nodes])  # (n, 2, 3), vertices in w
        idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        corners = np.stack([b[:, idx[:, 0], 0], b[:, idx[:, 1], 1], b[:, idx[:, 2], 2]], axis=-1)  # (n, 8, 3)
        X = (corners - np.asarray(pos_w)) @ np.asarray(C_wc)
        z = X[..., 2]
        front = np.all(z > 1e-3, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cam.f_px * X[..., 0] / z + self.cam.cx_px
            v = self.cam.f_px * X[..., 1] / z + self.cam.cy_px
        off = (
            (u.max(1) < x0 - margin_px) | (u.min(1) > x0 + w - 1 + margin_px)
            | (v.max(1) < y0 - margin_px) | (v.min(1) > y0 + h - 1 + margin_px)
        )  # fmt: skip
        return ~front | ~off

    def _hold(self, need, t_s: float | None) -> None:
        """Put exactly the tiles ``need`` in the scene, the moving parts where they are at ``t_s``
        (None: at rest, no cars)."""
        self._window_synced = False  # the scene changes: the next window() uploads what is new
        for ij in list(self._in_scene):
            if ij not in need:
                for node in self._in_scene.pop(ij):
                    self._scene.remove_node(node)
        self.model.prefetch_textures([ij for ij in need if ij not in self._cache])
        for ij in need:
            meshes = self._tile_meshes(ij, need)
            if ij not in self._in_scene:
                self._in_scene[ij] = [self._scene.add(m) for m in meshes]
            if ij in self._moving:
                self._move(ij, t_s)
        for node in self._dynamic:  # the cars of the previous exposure
            self._scene.remove_node(node)
        self._dynamic = []
        if t_s is not None:
            for part in self.model.moving_parts(float(t_s), need):
                self._dynamic.append(self._scene.add(self._mesh(part, self.model.textures[part.texture])))

    def labels(self, nodes=None) -> np.ndarray:
        """The cause code (:mod:`scenegen.world.masks`) of every pixel of the view :meth:`render`
        drew last, uint8 (h, w): the same scene in flat colours, one per cause (``nodes``: only
        those, as :meth:`window` draws them)."""
        seg = {n: np.full(3, code_of(n.mesh.name or "")) for n in (self._scene.mesh_nodes if nodes is None else nodes)}
        color, _ = self._r.render(self._scene, flags=self._pr.RenderFlags.SEG, seg_node_map=seg)
        return np.ascontiguousarray(color[..., 0])

    def close(self):
        self._r.delete()


class OrthoRenderer(Renderer):
    """Orthographic views of the static world (crowns at rest, no cars, markers): the truth
    products' pass (:mod:`scenegen.products`). A view is ``width_px`` x ``height_px`` square
    pixels over a rectangle of a plane, looking down along the plane's normal."""

    def __init__(self, scene: SceneModel, width_px: int, height_px: int, cache_tiles: int = 64):
        pr = _import_pyrender()
        self._pr, self.model, self.cam, self.max_range_m = pr, scene, None, None
        self.width_px, self.height_px = int(width_px), int(height_px)
        self._scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
        self._scene._mesh_nodes = _DrawOrder()
        self._camera = pr.OrthographicCamera(xmag=1.0, ymag=1.0, znear=1.0, zfar=2.0)
        self._cam_node = self._scene.add(self._camera, pose=np.eye(4))
        try:
            self._r = pr.OffscreenRenderer(self.width_px, self.height_px)
        except Exception as e:
            raise RenderError(f"cannot create an OSMesa context: {e}") from e
        self._shared, self._cache, self._cache_tiles = {}, OrderedDict(), cache_tiles
        self._in_scene, self._moving, self._dynamic = {}, {}, []
        for part in scene.marker_parts:
            self._scene.add(self._mesh(part, scene.textures[part.texture]))

    def view(self, pose_gl: np.ndarray, pixel_m: float, depth_range_m: float, tiles):
        """RGB uint8 (h, w, 3), the distance (m, float64; inf: nothing) from the view's plane
        along its normal, and the cause codes (:mod:`scenegen.world.masks`, uint8) of the view
        from ``pose_gl`` (4 x 4, OpenGL axes: the plane is the camera's x-y, looking down its -z)
        over ``tiles``, ``pixel_m`` a pixel's side in the plane, surfaces up to
        ``depth_range_m`` below it."""
        self._hold(list(tiles), None)
        cam = self._camera
        cam.ymag = 0.5 * self.height_px * pixel_m  # pyrender sets xmag from the aspect ratio
        cam.xmag = 0.5 * self.width_px * pixel_m
        cam.znear, cam.zfar = 0.5, float(depth_range_m) + 0.5
        self._scene.set_pose(self._cam_node, np.asarray(pose_gl, float))
        color, d = self._r.render(self._scene, flags=self._pr.RenderFlags.FLAT)
        # pyrender linearises every depth buffer as a perspective one's: for an orthographic
        # projection (NDC depth (2 s - f - n) / (f - n) at distance s) that gives
        # n f / (f + n - s); undo it
        n, f = cam.znear, cam.zfar
        dist = np.full(d.shape, np.inf)
        hit = d > 0
        dist[hit] = f + n - n * f / d[hit].astype(np.float64)
        return np.ascontiguousarray(color[..., :3]), dist, self.labels()


def render_orthophoto(scene: SceneModel, x0: float, x1: float, y0: float, y1: float, gsd_m: float) -> np.ndarray:
    """An orthographic view from above of the rectangle [x0, x1] x [y0, y1] of w (m), RGB uint8,
    one pixel per ``gsd_m``, north up."""
    pr = _import_pyrender()
    w, h = int(round((x1 - x0) / gsd_m)), int(round((y1 - y0) / gsd_m))
    sc = pr.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
    zr = scene.z_range
    top = zr[1] + 10.0
    cam = pr.OrthographicCamera(xmag=(x1 - x0) / 2, ymag=(y1 - y0) / 2, znear=1.0, zfar=top - zr[0] + 10.0)
    pose = np.eye(4)
    pose[:3, 3] = [(x0 + x1) / 2, (y0 + y1) / 2, top]  # OpenGL camera looking down -z, y north
    sc.add(cam, pose=pose)
    helper = Renderer.__new__(Renderer)
    helper._pr, helper._shared, helper.model = pr, {}, scene
    S = scene.spec.tile_m
    texels = 16  # two texels per output pixel are enough: coarser tile textures, same ground
    while texels < 2 * S / gsd_m and texels < scene.spec.tile_texels:
        texels *= 2
    for i in range(int(np.floor(x0 / S)), int(np.floor(x1 / S)) + 1):
        for j in range(int(np.floor(y0 / S)), int(np.floor(y1 / S)) + 1):
            parts, tex = scene.tile_parts(i, j, texels)
            for p in parts:
                sc.add(helper._mesh(p, tex if p.texture.startswith("tile_") else scene.textures[p.texture]))
    for p in scene.marker_parts:
        sc.add(helper._mesh(p, scene.textures[p.texture]))
    r = pr.OffscreenRenderer(w, h)
    try:
        color, _ = r.render(sc, flags=pr.RenderFlags.FLAT)
    finally:
        r.delete()
    return np.ascontiguousarray(color[..., :3])


def check_offscreen() -> str:
    """Render a 64 x 64 frame off-screen; return the GL renderer string or raise RenderError."""
    pr = _import_pyrender()
    try:
        r = pr.OffscreenRenderer(64, 64)
        sc = pr.Scene(bg_color=[0.2, 0.4, 0.6, 1.0])
        sc.add(pr.IntrinsicsCamera(50, 50, 32, 32), pose=np.eye(4))
        color, _ = r.render(sc, flags=pr.RenderFlags.FLAT)
        from OpenGL.GL import GL_RENDERER, glGetString

        name = glGetString(GL_RENDERER).decode()
        r.delete()
    except Exception as e:
        raise RenderError(f"off-screen rendering failed: {e}") from e
    if abs(int(color[0, 0, 2]) - 153) > 2:
        raise RenderError(f"off-screen rendering returned wrong pixels: {color[0, 0].tolist()}")
    return name


if __name__ == "__main__":
    print(f"off-screen rendering works: {check_offscreen()}")
