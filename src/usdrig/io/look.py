"""The look of a model as a reader found it: materials, textures, UV sets, vertex colours.

Plain data only (numpy arrays and frozen dataclasses, no ``pxr``), carried in
:attr:`usdrig.io.scene.Scene.look` from the reader to the writer
(:mod:`usdrig.usd.look`), which turns it into ``UsdPreviewSurface`` networks.
The values keep glTF's meaning (its factors, its UV convention with V down);
the writer does the conversion to USD's conventions, in one place.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Image", "Look", "Material", "TextureRef", "UsdLook", "UsdPrimvar", "UsdTexture"]

WRAPS = ("repeat", "clamp", "mirror")  # the UsdUVTexture wrap tokens


@dataclass(frozen=True)
class TextureRef:
    """One use of an image by a material slot."""

    image: int  # index into Look.images
    uv_set: int = 0  # TEXCOORD_n (after KHR_texture_transform's texCoord override)
    wrap_s: str = "repeat"  # one of WRAPS
    wrap_t: str = "repeat"
    # KHR_texture_transform, in glTF's UV space (V down); None where absent.
    offset: tuple[float, float] | None = None
    rotation: float = 0.0  # radians
    scale: tuple[float, float] = (1.0, 1.0)
    amount: float = 1.0  # normalTexture.scale or occlusionTexture.strength


@dataclass(frozen=True)
class Material:
    """A glTF metallic-roughness material, factors and texture references."""

    name: str  # as in the file ("" if unnamed)
    where: str  # "materials[3]"
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    base_color_texture: TextureRef | None = None
    metallic: float = 1.0
    roughness: float = 1.0
    metallic_roughness_texture: TextureRef | None = None  # G roughness, B metallic
    normal_texture: TextureRef | None = None  # amount = normal scale
    occlusion_texture: TextureRef | None = None  # R occlusion, amount = strength
    emissive: tuple[float, float, float] = (0.0, 0.0, 0.0)  # times emissive_strength
    emissive_texture: TextureRef | None = None
    alpha_mode: str = "OPAQUE"  # OPAQUE, MASK or BLEND
    alpha_cutoff: float = 0.5
    double_sided: bool = False

    def textures(self) -> tuple[tuple[str, TextureRef], ...]:
        """(slot, reference) of every texture the material uses, in a fixed order."""
        slots = (
            ("baseColor", self.base_color_texture),
            ("metallicRoughness", self.metallic_roughness_texture),
            ("normal", self.normal_texture),
            ("occlusion", self.occlusion_texture),
            ("emissive", self.emissive_texture),
        )
        return tuple((s, t) for s, t in slots if t is not None)


@dataclass(frozen=True)
class Image:
    """An image's bytes, or None where it could not be found (a warning was given)."""

    name: str  # a file-name stem: the image's name, or its URI's stem, or ""
    extension: str  # ".png", ".jpg", ".webp", ... from the MIME type, URI or bytes
    data: bytes | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Look:
    """Everything the writer needs to make the output look like the input."""

    materials: tuple[Material, ...]
    images: tuple[Image, ...]
    prim_material: np.ndarray  # (M,) int64 index into materials, -1 for none
    # uvs[k]: (P, 2) float32 TEXCOORD_k of every scene point, in glTF's
    # convention (V down); rows of prims without that set are 0 and
    # prim_uv[:, k] is False for them.
    uvs: tuple[np.ndarray, ...] = ()
    prim_uv: np.ndarray | None = None  # (M, K) bool: prim m has TEXCOORD_k
    # (P, 4) float32 COLOR_0 (linear RGBA) of every scene point; rows of prims
    # without colours are 1 and prim_color[m] is False for them.
    colors: np.ndarray | None = None
    prim_color: np.ndarray | None = None  # (M,) bool
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        m = self.prim_material.shape[0]
        if self.prim_uv is None:
            object.__setattr__(self, "prim_uv", np.zeros((m, len(self.uvs)), bool))
        if self.prim_uv.shape != (m, len(self.uvs)):
            raise ValueError("Look.prim_uv must be (M, number of UV sets)")
        if (self.colors is None) != (self.prim_color is None):
            raise ValueError("Look.colors and Look.prim_color go together")


# --------------------------------------------------------------------------
# USD input: the networks as they are, not translated


@dataclass(frozen=True)
class UsdTexture:
    """An asset file a copied network refers to, as the USD reader found it."""

    source: str  # the asset path as the flattened input has it (anchored to its layer)
    name: str  # a file-name stem from the resolved path
    extension: str  # ".png", ".jpg", ... from the resolved path ("" if none)
    data: bytes | None = field(default=None, repr=False)  # None: missing, refused or UDIM


@dataclass(frozen=True)
class UsdPrimvar:
    """One primvar the networks read (``st`` and every reader's ``varname``), over the scene.

    ``interpolation[m]`` is the interpolation prim ``m`` authors ("" where it
    has none); its values are in the array of that kind, rows of other prims
    being zero: ``vertex`` and ``varying`` in ``points`` (P, k) by scene
    point, ``faceVarying`` in ``corners`` (T, 3, k) by scene triangle corner,
    ``uniform`` in ``faces`` (T, k) by scene triangle, ``constant`` in
    ``constants[m]`` (k,). Indexed primvars arrive flattened.
    """

    name: str  # without the "primvars:" namespace
    type_name: str  # Sdf value type of the array, e.g. "texCoord2f[]"
    element_size: int
    interpolation: tuple[str, ...]  # (M,)
    points: np.ndarray | None = None
    corners: np.ndarray | None = None
    faces: np.ndarray | None = None
    constants: dict[int, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class UsdLook:
    """A USD input's bound materials, their per-triangle bindings and the primvars they read.

    ``layer`` is the text of a layer holding every bound Material, copied
    whole from the flattened input, at ``/Looks/<names[i]>``.
    ``tri_material`` (T, 2) is the material index each scene triangle is bound
    to for the ``full`` and the ``preview`` purpose (as
    ``UsdShade.MaterialBindingAPI.ComputeBoundMaterial`` resolves them on the
    prim or its ``materialBind`` GeomSubset), -1 for none.
    """

    layer: str
    names: tuple[str, ...]  # (N,) output prim names, valid and unique
    sources: tuple[str, ...]  # (N,) the Materials' paths on the input stage
    tri_material: np.ndarray  # (T, 2) int64
    primvars: tuple[UsdPrimvar, ...] = ()
    textures: tuple[UsdTexture, ...] = ()
    double_sided: np.ndarray | None = None  # (M,) bool, the prims' doubleSided
    warnings: tuple[str, ...] = ()
