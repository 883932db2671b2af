"""The mold kinds a case file names: validated parameters that build a :class:`Mold`.

:data:`MOLD_SHAPES` maps a ``kind`` to a frozen pydantic model of the ``[mold]`` table of
a 3D flow case; :func:`mold_shape_union` is the discriminated union of all of them that
the case schema uses, so the schema lists no kind by hand. Every shape has a mold
``temperature`` (K) and

* :meth:`MoldShape.build`: the :class:`Mold` (both surfaces at stroke 0; a plate kind in
  its closed shape, which a run opens to the stacks);
* :attr:`MoldShape.start_gap`: the initial gap (m) of a flat mold, ``None`` for a mold
  given by its closed shape;
* :attr:`MoldShape.closed_thickness`: the thickness (m) at which a shaped mold is closed,
  ``None`` for a flat one;
* :attr:`MoldShape.footprint`: ``(length, width)`` (m) of the mold's (x, y) extent;
* :meth:`MoldShape.grid_height`: the height (m) the flow grid covers: the gap of a flat
  mold; for a shaped mold its relief (deepest rib or bead, dome height, depth range of a
  heightmap, z extent of an STL body less its closed thickness) plus the larger of the
  closed thickness and the highest stack top, as the mold opens to the stacks.

Kinds: ``flat_box``, ``flat_channel`` (:func:`~smcsim.geometry.shapes.flat_box`,
:func:`~smcsim.geometry.shapes.flat_channel`), ``ribbed_plate``, ``beaded_plate``,
``dome`` (:mod:`~smcsim.geometry.shapes`), ``heightmap`` (a gray image or a ``.npy`` array
of gray values, :func:`~smcsim.geometry.sources.from_gray`) and ``stl`` (a closed STL body
of the part, :func:`~smcsim.geometry.sources.from_stl`).

A ``path`` is resolved when the table is validated: an absolute path stays, a relative one
is joined to ``case_dir`` of the validation context (pydantic's
``model_validate(data, context={"case_dir": ...})``; the case file's folder) or, without
it, to the current directory. A missing or unreadable file is refused then, as
``mold.path = 'part.stl': file not found (expected an existing file at ...)``.

Adding a mold shape is one class in this module and its test: subclass
:class:`MoldShape` (or :class:`ClosedShape` for a mold given by its closed shape, which
needs ``thickness`` and a ``relief``), decorate it with ``@MOLD_SHAPES.register("kind")``,
give it ``kind: Literal["kind"] = "kind"`` and its fields with SI defaults, and implement
``build`` (plus ``start_gap``, ``closed_thickness``, ``footprint``, ``grid_height`` where
the base's do not fit); add its test to ``tests/test_mold_shapes.py``. The schema picks it
up through :func:`mold_shape_union`.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationInfo,
    field_validator,
    model_validator,
)

from smcsim._registry import Registry
from smcsim.core import validate
from smcsim.geometry.mold import Mold
from smcsim.geometry.shapes import (
    Bead,
    Rib,
    beaded_plate,
    dome,
    flat_box,
    flat_channel,
    ribbed_plate,
)
from smcsim.geometry.sources import (
    from_gray,
    from_stl,
    read_gray_array,
    read_gray_image,
    read_stl_triangles,
)

__all__ = [
    "MOLD_SHAPES",
    "BeadTable",
    "BeadedPlateShape",
    "ClosedShape",
    "DomeShape",
    "FlatBoxShape",
    "FlatChannelShape",
    "HeightmapShape",
    "MoldShape",
    "RibTable",
    "RibbedPlateShape",
    "StlShape",
    "mold_shape_union",
    "parse_mold_shape",
]

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]

MOLD_SHAPES: Registry[type[MoldShape]] = Registry("mold shape")


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


class MoldShape(_Frozen):
    """Base of the mold shapes: ``kind`` and the mold ``temperature`` (K, > 0)."""

    kind: str
    temperature: Positive = 418.15

    def build(self) -> Mold:
        """The mold (surfaces at stroke 0; a shaped mold closed at its thickness)."""
        raise NotImplementedError

    @property
    def start_gap(self) -> float | None:
        """Initial gap (m) of a flat mold; ``None`` for a mold given by its closed shape,
        which the run opens to the stacks."""
        return None

    @property
    def closed_thickness(self) -> float | None:
        """Thickness (m) at which a shaped mold is closed; ``None`` for a flat mold."""
        return None

    @property
    def footprint(self) -> tuple[float, float]:
        """``(length, width)`` (m) of the mold's extent in x and y."""
        return (self.length, self.width)

    def grid_height(self, stack_top: float) -> float:
        """Height (m) the flow grid covers when the highest stack top is ``stack_top`` (m;
        ``origin[2] + size[2]`` of a stack, for a draped one its top above the lower
        mold)."""
        raise NotImplementedError


# -- flat plates -------------------------------------------------------------------------------


class _FlatShape(MoldShape):
    """Flat plates ``length`` x ``width`` (m) with the initial ``gap`` (m)."""

    length: Positive = 0.1
    width: Positive = 0.1
    gap: Positive = 0.005

    @property
    def start_gap(self) -> float:
        return self.gap

    def grid_height(self, stack_top: float) -> float:
        """The gap (m): the grid of a flat mold spans its gap whatever the stacks."""
        return self.gap


@MOLD_SHAPES.register("flat_box")
class FlatBoxShape(_FlatShape):
    """Flat plates closed on all four sides (:func:`~smcsim.geometry.shapes.flat_box`)."""

    kind: Literal["flat_box"] = "flat_box"

    def build(self) -> Mold:
        return flat_box(self.length, self.width, self.gap)


@MOLD_SHAPES.register("flat_channel")
class FlatChannelShape(_FlatShape):
    """Flat plates open at x = length (:func:`~smcsim.geometry.shapes.flat_channel`)."""

    kind: Literal["flat_channel"] = "flat_channel"

    def build(self) -> Mold:
        return flat_channel(self.length, self.width, self.gap)


# -- molds given by their closed shape -----------------------------------------------------------


class ClosedShape(MoldShape):
    """A mold given by its closed shape of ``thickness`` (m); the run raises the upper
    half to the stacks. ``relief`` (m) is the mold's depth below the plate."""

    thickness: Positive = 0.003

    @property
    def closed_thickness(self) -> float:
        return self.thickness

    @property
    def relief(self) -> float:
        """Depth (m) of the features below the plate (0 for none)."""
        raise NotImplementedError

    def grid_height(self, stack_top: float) -> float:
        """``relief + max(closed_thickness, stack_top)`` (m): the closed mold's relief
        below the plate plus the plate, raised to the highest stack top."""
        return self.relief + max(self.closed_thickness, stack_top)


class RibTable(_Frozen):
    """A rib groove in the lower mold (:class:`~smcsim.geometry.shapes.Rib`): centre line
    at ``position`` (m) across ``direction``, ``width`` (m) at the plate, ``height`` (m)
    deep, flanks at ``draft_deg`` (degrees from z, in [0, 45))."""

    position: float
    direction: Literal["x", "y"] = "y"
    width: Positive
    height: Positive
    draft_deg: Annotated[float, Field(ge=0.0, lt=45.0)] = 0.0

    @model_validator(mode="after")
    def _valid_rib(self) -> RibTable:
        self.feature()
        return self

    def feature(self) -> Rib:
        """The geometry's :class:`~smcsim.geometry.shapes.Rib`."""
        return Rib(**self.model_dump())


@MOLD_SHAPES.register("ribbed_plate")
class RibbedPlateShape(ClosedShape):
    """A plate ``length`` x ``width`` x ``thickness`` (m, the final gap) with rib grooves
    cut into the lower mold; ``resolution`` (m) of the height-field raster."""

    kind: Literal["ribbed_plate"] = "ribbed_plate"
    length: Positive = 0.1
    width: Positive = 0.1
    thickness: Positive = 0.003
    ribs: list[RibTable] = Field(default_factory=list)
    resolution: Positive = 0.0005

    @model_validator(mode="after")
    def _ribs_on_the_plate(self) -> RibbedPlateShape:
        ribs = [rib.feature() for rib in self.ribs]  # positions checked on a 2 x 2 raster
        ribbed_plate(
            self.length, self.width, self.thickness, ribs,
            resolution=max(self.length, self.width),
        )  # fmt: skip
        return self

    @property
    def relief(self) -> float:
        """The deepest rib's height (m), 0 without ribs."""
        return max((rib.height for rib in self.ribs), default=0.0)

    def build(self) -> Mold:
        ribs = [rib.feature() for rib in self.ribs]
        return ribbed_plate(
            self.length, self.width, self.thickness, ribs, resolution=self.resolution
        )


class BeadTable(_Frozen):
    """A bead (:class:`~smcsim.geometry.shapes.Bead`): cosine profile ``width`` (m) wide
    and ``depth`` (m) deep, centre line at ``position`` (m) across ``direction``."""

    position: float
    direction: Literal["x", "y"] = "y"
    width: Positive
    depth: Positive

    @model_validator(mode="after")
    def _valid_bead(self) -> BeadTable:
        self.feature()
        return self

    def feature(self) -> Bead:
        """The geometry's :class:`~smcsim.geometry.shapes.Bead`."""
        return Bead(**self.model_dump())


@MOLD_SHAPES.register("beaded_plate")
class BeadedPlateShape(ClosedShape):
    """A plate ``length`` x ``width`` x ``thickness`` (m, the final gap) with beads pressed
    into both surfaces; ``resolution`` (m) of the height-field raster."""

    kind: Literal["beaded_plate"] = "beaded_plate"
    length: Positive = 0.1
    width: Positive = 0.1
    thickness: Positive = 0.003
    beads: list[BeadTable] = Field(default_factory=list)
    resolution: Positive = 0.0005

    @model_validator(mode="after")
    def _beads_on_the_plate(self) -> BeadedPlateShape:
        beads = [bead.feature() for bead in self.beads]
        beaded_plate(
            self.length, self.width, self.thickness, beads,
            resolution=max(self.length, self.width),
        )  # fmt: skip
        return self

    @property
    def relief(self) -> float:
        """The deepest bead's depth (m), 0 without beads."""
        return max((bead.depth for bead in self.beads), default=0.0)

    def build(self) -> Mold:
        beads = [bead.feature() for bead in self.beads]
        return beaded_plate(
            self.length, self.width, self.thickness, beads, resolution=self.resolution
        )


@MOLD_SHAPES.register("dome")
class DomeShape(ClosedShape):
    """The double curved dome (thesis 8.1, :func:`~smcsim.geometry.shapes.dome`):
    footprint ``length`` x ``width``, wall ``thickness``, cap ``height`` and raster
    ``resolution``, all m."""

    kind: Literal["dome"] = "dome"
    length: Positive = 0.120
    width: Positive = 0.094
    thickness: Positive = 0.002
    height: Positive = 0.020
    resolution: Positive = 0.001

    @property
    def relief(self) -> float:
        """The cap height (m)."""
        return self.height

    def build(self) -> Mold:
        return dome(self.length, self.width, self.thickness, self.height, self.resolution)


# -- molds from files ---------------------------------------------------------------------------


def _resolve(value: Path, info: ValidationInfo) -> Path:
    """``value`` as an absolute path: relative ones joined to ``info.context["case_dir"]``
    (else the current directory); ``ValueError`` naming ``mold.path`` if no file is there."""
    path = Path(value)
    if not path.is_absolute():
        context = info.context if isinstance(info.context, dict) else {}
        base = context.get("case_dir")
        path = (Path.cwd() if base is None else Path(base)) / path
    if not path.is_file():
        raise validate.error("mold.path", str(value), "file not found",
                             f"an existing file at {path}")  # fmt: skip
    return path


def _stamp(path: Path) -> tuple[str, int, int]:
    """Key of a file's cached content: path, modification time and size."""
    status = path.stat()
    return (str(path), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=8)
def _gray(stamp: tuple[str, int, int]) -> np.ndarray:
    path = Path(stamp[0])
    gray = read_gray_array(path) if path.suffix.lower() == ".npy" else read_gray_image(path)
    gray = np.array(gray, dtype=float)
    gray.setflags(write=False)
    return gray


@functools.lru_cache(maxsize=8)
def _stl_bounds(stamp: tuple[str, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest corner (3,) of the STL body, in the file's units."""
    points = read_stl_triangles(stamp[0]).reshape(-1, 3)
    return points.min(axis=0), points.max(axis=0)


@functools.lru_cache(maxsize=4)
def _stl_mold(stamp: tuple[str, int, int], resolution: float, scale: float) -> Mold:
    return from_stl(stamp[0], resolution, scale=scale)


def _unreadable(shape: MoldShape, what: str, error: Exception) -> ValueError:
    reason = str(error).strip() or type(error).__name__
    return validate.error("mold.path", str(shape.path), f"not a readable {what}: {reason}",
                          _EXPECTED[shape.kind])  # fmt: skip


_EXPECTED = {
    "heightmap": "a PNG gray image or a .npy array (nx, ny) of gray values in [0, 1]",
    "stl": "a closed (watertight) STL body of the part",
}


@MOLD_SHAPES.register("heightmap")
class HeightmapShape(ClosedShape):
    """A shell of constant vertical ``thickness`` (m) whose lower surface lies ``depth *
    gray`` (m) below z = 0 over ``length`` x ``width`` (m), one raster node per value.

    ``path``: a grayscale image (PNG; RGB counts by its luminance; columns along x, the top
    row at y = width, as :func:`~smcsim.geometry.sources.from_image`) or a ``.npy`` file of
    a 2D float array of gray values in [0, 1] (0: at z = 0, 1: ``depth`` deep) in raster
    layout: entry ``[i, j]`` lies at ``x = i length / (nx - 1)``, ``y = j width / (ny -
    1)``, i.e. the array's first axis runs along x (the transpose of the image's rows)."""

    kind: Literal["heightmap"] = "heightmap"
    path: Path
    length: Positive = 0.1
    width: Positive = 0.1
    depth: Positive = 0.005
    thickness: Positive = 0.003

    @field_validator("path", mode="after")
    @classmethod
    def _existing(cls, value: Path, info: ValidationInfo) -> Path:
        return _resolve(value, info)

    @model_validator(mode="after")
    def _readable(self) -> HeightmapShape:
        try:
            _ = self.gray
        except Exception as error:  # any reader's failure is a bad file for the case
            raise _unreadable(self, "gray image or .npy array", error) from None
        return self

    @property
    def gray(self) -> np.ndarray:
        """Gray values (nx, ny) in [0, 1] in raster layout (read-only, cached per file)."""
        return _gray(_stamp(self.path))

    @property
    def relief(self) -> float:
        """``depth * (max(gray) - min(gray))`` (m): the range of the lower surface."""
        gray = self.gray
        return self.depth * float(gray.max() - gray.min())

    def build(self) -> Mold:
        return from_gray(
            self.gray, self.length, self.width, self.depth, self.thickness, self.path.stem
        )


@MOLD_SHAPES.register("stl")
class StlShape(MoldShape):
    """The closed STL body of the part at ``path``, its coordinates times ``scale`` in m
    (0.001 for a body drawn in mm), cast with vertical rays on a raster of spacing at most
    ``resolution`` (m) over its (x, y) bounding box
    (:func:`~smcsim.geometry.sources.from_stl`): the lowest hit is the lower mold, the
    highest the upper mold closed on the part; nodes without a hit lie outside the
    outline. The stacks' coordinates are the body's (in m)."""

    kind: Literal["stl"] = "stl"
    path: Path
    resolution: Positive = 0.0005
    scale: Positive = 1.0

    @field_validator("path", mode="after")
    @classmethod
    def _existing(cls, value: Path, info: ValidationInfo) -> Path:
        return _resolve(value, info)

    @model_validator(mode="after")
    def _readable(self) -> StlShape:
        try:
            _stl_bounds(_stamp(self.path))
        except Exception as error:  # trimesh raises many kinds for a bad file
            raise _unreadable(self, "STL body", error) from None
        return self

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest corner (3,) (m) of the body's bounding box."""
        low, high = _stl_bounds(_stamp(self.path))
        return low * self.scale, high * self.scale

    @property
    def footprint(self) -> tuple[float, float]:
        low, high = self.bounds
        return (float(high[0] - low[0]), float(high[1] - low[1]))

    @property
    def closed_thickness(self) -> float:
        """The thinnest vertical wall (m) inside the outline of the cast mold."""
        mold = self.build()
        return float(np.min((mold.upper - mold.lower)[mold.inside]))

    def grid_height(self, stack_top: float) -> float:
        """``relief + max(closed_thickness, stack_top)`` (m) as for the plate kinds, with
        the relief the body's z extent less its closed thickness (exact for a plate on
        z = 0 with features below it, an estimate for other bodies)."""
        low, high = self.bounds
        thickness = self.closed_thickness
        relief = float(high[2] - low[2]) - thickness
        return relief + max(thickness, stack_top)

    def build(self) -> Mold:
        """The cast mold (cached per file, resolution and scale; a :class:`Mold` is
        read-only)."""
        return _stl_mold(_stamp(self.path), self.resolution, self.scale)


# -- the union the schema uses --------------------------------------------------------------------


def mold_shape_union() -> Any:
    """``Annotated[Union[...every registered shape...], Field(discriminator="kind")]``:
    the type of a case's ``[mold]`` table."""
    classes = tuple(MOLD_SHAPES[name] for name in MOLD_SHAPES)
    return Annotated[Union[classes], Field(discriminator="kind")]  # noqa: UP007


@functools.cache
def _adapter() -> TypeAdapter:
    return TypeAdapter(mold_shape_union())


def parse_mold_shape(data: dict[str, Any], *, case_dir: str | Path | None = None) -> MoldShape:
    """The mold shape of a ``[mold]`` table ``data`` (``kind`` picks the class); relative
    paths are taken from ``case_dir`` (else the current directory). Raises pydantic's
    ``ValidationError`` for a bad table."""
    context = {} if case_dir is None else {"case_dir": Path(case_dir)}
    return _adapter().validate_python(data, context=context)
