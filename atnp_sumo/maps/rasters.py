"""Real gridded-population rasters (GPWv4, WorldPop, ...) resampled onto a region's grid.

:func:`load_population_raster` reads a population-COUNT raster (people per cell, not people per
km²) as a GeoTIFF or an ESRI ASCII grid, reads only the window that covers the region, and spreads
every source cell's people over the region's square cells in proportion to the area it covers,
so the people living inside the square are conserved.

Resampling is by supersampling: each source cell is split into ``s x s`` equal sub-cells, and
each sub-cell's ``people / s²`` go to the target cells its footprint covers, split by overlap
(at most 2 x 2 cells, since a sub-cell is at most a quarter of a target cell: ``s`` is the
smallest giving that). As the window covers only the region, the number of sub-cells stays near
``max(window cells, 16 x target cells)``. The source cell corners are projected with pyproj and the
sub-cell centres interpolated bilinearly between them; over one cell (a kilometre or so) the map
projection is affine to far below a metre, so this equals projecting every sub-point at ``s²``
times fewer pyproj calls. Splitting each sub-cell by overlap rather than dropping it whole into
the cell holding its centre makes a target cell's share right to second order in the source
grid's rotation against the region frame (GPW onto UTM: ~1e-4 of a cell's people) and removes
the moire a point-sampled resampling leaves.

Georeferencing is the raster's: the GeoTIFF tags (ModelPixelScale + ModelTiepoint, or an
axis-aligned ModelTransformation; the GeoKeyDirectory for the EPSG code and PixelIsArea/Point),
or an ASCII grid's header and optional ``.prj`` sidecar. ``crs=`` overrides the file's CRS.
Cells that are nodata (the GDAL_NODATA tag or the ASCII NODATA_value), not finite, or negative
(GPW marks water with -3.4e38) hold nobody.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyproj
import tifffile

from atnp_sumo.errors import InputError
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.regions import Region

#: File-name endings this module reads.
GEOTIFF_SUFFIXES = (".tif", ".tiff")
ASCII_SUFFIXES = (".asc",)

#: Sub-cells are at most this fraction of a target cell across ...
_SUBPOINT_FRACTION = 1.0 / 4.0
#: ... with at most this many per source-cell side. The work stays bounded regardless: the window
#: only covers the region, so a coarse raster has few cells to split finely.
_MAX_SUBPOINTS_PER_SIDE = 256
#: Sub-points placed per vectorised batch (bounds the transient memory to some tens of MB).
_BATCH_SUBPOINTS = 250_000

# GeoTIFF tags and keys (GeoTIFF 1.1, OGC 19-008r4).
_TAG_PIXEL_SCALE = 33550
_TAG_TIEPOINT = 33922
_TAG_TRANSFORMATION = 34264
_TAG_GEOKEY_DIRECTORY = 34735
_TAG_GEO_DOUBLE_PARAMS = 34736
_TAG_GEO_ASCII_PARAMS = 34737
_TAG_GDAL_NODATA = 42113
_KEY_MODEL_TYPE = 1024
_KEY_RASTER_TYPE = 1025
_KEY_GEOGRAPHIC_TYPE = 2048
_KEY_PROJECTED_TYPE = 3072
_MODEL_PROJECTED, _MODEL_GEOGRAPHIC, _MODEL_GEOCENTRIC = 1, 2, 3
_RASTER_PIXEL_IS_AREA, _RASTER_PIXEL_IS_POINT = 1, 2
_USER_DEFINED = 32767

# ESRI ASCII grid header keys (lower case), with the kind of value each takes.
_ASCII_KEYS = {
    "ncols": int,
    "nrows": int,
    "xllcorner": float,
    "xllcenter": float,
    "yllcorner": float,
    "yllcenter": float,
    "cellsize": float,
    "dx": float,
    "dy": float,
    "nodata_value": float,
}


@dataclass(frozen=True)
class _Georef:
    """Where a raster's cells are: cell (r, c) spans x in x0 + [c, c+1]*dx, y in y0 + [r, r+1]*dy.

    ``x0, y0`` is the outer corner of cell (0, 0); ``dx, dy`` are signed (a north-up raster has
    ``dy < 0``), in the units of ``crs``.
    """

    nrows: int
    ncols: int
    x0: float
    y0: float
    dx: float
    dy: float
    crs: pyproj.CRS


@dataclass(frozen=True)
class _Window:
    """Rows ``r0:r1`` and columns ``c0:c1`` of the raster (half-open)."""

    r0: int
    r1: int
    c0: int
    c1: int


def load_population_raster(path: str | Path, region: Region, *,
                           crs: str | pyproj.CRS | None = None) -> PopulationGrid:
    """Read a population-count raster and resample it onto ``region``'s grid, conserving people.

    ``path`` is a GeoTIFF (``.tif``/``.tiff``) or an ESRI ASCII grid (``.asc``, CRS from a
    sidecar ``.prj`` if present, else EPSG:4326). ``crs`` (anything pyproj accepts) overrides the
    CRS the file states. Returns ``region.cells_per_side`` square cells of ``region.cell_m``
    with the people of every source cell spread over the target cells its area covers; people
    in source cells (or parts of them) outside the square are dropped.

    Raises :class:`InputError` naming the file for a missing or unreadable file, an unsupported
    extension, a malformed header or data row, missing georeferencing, an unknown CRS, or a
    raster that does not overlap the region.
    """
    path = Path(path)
    override = None if crs is None else _parse_crs(crs, file=path, key="crs")
    if not path.is_file():
        raise InputError("population raster not found", file=path)
    suffix = path.suffix.lower()
    if suffix in GEOTIFF_SUFFIXES:
        people, georef, window = _read_geotiff(path, region, override)
    elif suffix in ASCII_SUFFIXES:
        people, georef, window = _read_ascii_grid(path, region, override)
    else:
        raise InputError(
            f"unsupported raster format {path.suffix!r} (expected one of "
            f"{', '.join(GEOTIFF_SUFFIXES + ASCII_SUFFIXES)})", file=path)
    grid = _resample(people, georef, window, region)
    return PopulationGrid(grid, region.cell_m, 0.0, 0.0, region.crs,
                          f"population raster {path.name}")


# ---------------------------------------------------------------------------------------------
# Shared geometry: the window over the region, nodata, and the people-conserving resampling.


def _parse_crs(value, *, file: Path, key: str) -> pyproj.CRS:
    try:
        return pyproj.CRS.from_user_input(value)
    except pyproj.exceptions.CRSError:
        raise InputError("unknown CRS (not one pyproj knows)", file=file, key=key,
                         value=value if isinstance(value, str | int) else str(value)) from None


def _region_outline(region: Region, points_per_edge: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """The square's boundary in the region's projected CRS (not the shifted frame) [m]."""
    t = np.linspace(0.0, region.width_m, points_per_edge)
    u = np.linspace(0.0, region.height_m, points_per_edge)
    x = np.concatenate([t, np.full_like(u, region.width_m), t[::-1], np.zeros_like(u)])
    y = np.concatenate([np.zeros_like(t), u, np.full_like(t, region.height_m), u[::-1]])
    x, y = x + region.origin[0], y + region.origin[1]
    return x, y


#: the most raster cells read over a region (and the widest row): 50 M cells is a 120 km square
#: at 17 m, far finer than any population grid; a header claiming more is refused
MAX_WINDOW_CELLS = 50_000_000


def _window_over_region(georef: _Georef, region: Region, path: Path) -> _Window:
    """The raster rows and columns whose cells may overlap the square, plus one cell of margin."""
    to_source = pyproj.Transformer.from_crs(pyproj.CRS(region.crs), georef.crs, always_xy=True)
    ox, oy = _region_outline(region)
    sx, sy = to_source.transform(ox, oy)
    sx, sy = np.asarray(sx, float), np.asarray(sy, float)
    finite = np.isfinite(sx) & np.isfinite(sy)
    if not finite.any():
        raise InputError(f"the region cannot be expressed in the raster's CRS "
                         f"({georef.crs.to_string()})", file=path)
    sx, sy = sx[finite], sy[finite]
    need_x = (float(sx.min()), float(sx.max()))
    need_y = (float(sy.min()), float(sy.max()))
    have_x = sorted((georef.x0, georef.x0 + georef.ncols * georef.dx))
    have_y = sorted((georef.y0, georef.y0 + georef.nrows * georef.dy))
    if not (have_x[0] < need_x[1] and need_x[0] < have_x[1]
            and have_y[0] < need_y[1] and need_y[0] < have_y[1]):
        raise InputError(
            f"raster does not overlap the region {region.name!r}: it covers x "
            f"[{have_x[0]:.6g}, {have_x[1]:.6g}], y [{have_y[0]:.6g}, {have_y[1]:.6g}] and the "
            f"region needs x [{need_x[0]:.6g}, {need_x[1]:.6g}], y [{need_y[0]:.6g}, "
            f"{need_y[1]:.6g}] (in {georef.crs.to_string()})", file=path)
    cols = sorted(((need_x[0] - georef.x0) / georef.dx, (need_x[1] - georef.x0) / georef.dx))
    rows = sorted(((need_y[0] - georef.y0) / georef.dy, (need_y[1] - georef.y0) / georef.dy))
    window = _Window(
        r0=max(0, math.floor(rows[0]) - 1), r1=min(georef.nrows, math.ceil(rows[1]) + 1),
        c0=max(0, math.floor(cols[0]) - 1), c1=min(georef.ncols, math.ceil(cols[1]) + 1),
    )
    cells = (window.r1 - window.r0) * (window.c1 - window.c0)
    if cells > MAX_WINDOW_CELLS or georef.ncols > MAX_WINDOW_CELLS:
        # checked before any array is made: a header can claim any size
        raise InputError(f"the raster's cells over the region ({cells:,} of "
                         f"{georef.nrows:,} x {georef.ncols:,}) exceed the limit of "
                         f"{MAX_WINDOW_CELLS:,}: resample it coarser", file=path)
    return window


def _people_from_values(values: np.ndarray, nodata: float | None) -> np.ndarray:
    """Raw cell values -> people per cell (float64): nodata, non-finite and negative become 0."""
    if nodata is not None and np.isfinite(nodata):
        if values.dtype.kind == "f":
            # Compare in the raster's own precision: "-3.4e38" parsed as float64 is not the
            # float32 the file stores, but they are the same float32.
            with np.errstate(over="ignore"):
                is_nodata = values == values.dtype.type(nodata)
        elif float(nodata).is_integer():
            is_nodata = values == nodata
        else:
            is_nodata = np.zeros(values.shape, bool)
    else:
        is_nodata = np.zeros(values.shape, bool)
    people = values.astype(np.float64)
    bad = is_nodata | ~np.isfinite(people) | (people < 0.0)
    people[bad] = 0.0
    return people


def _subpoints_per_side(corner_x: np.ndarray, corner_y: np.ndarray, cell_m: float) -> int:
    """``s`` making sub-cells of the largest source cell <= cell_m/4 across (1 <= s <= 256)."""
    along_cols = np.hypot(np.diff(corner_x, axis=1), np.diff(corner_y, axis=1))
    along_rows = np.hypot(np.diff(corner_x, axis=0), np.diff(corner_y, axis=0))
    sizes = np.concatenate([along_cols.ravel(), along_rows.ravel()])
    sizes = sizes[np.isfinite(sizes)]
    if sizes.size == 0:
        return 1
    source_cell = float(np.max(sizes))
    s = math.ceil(source_cell / (cell_m * _SUBPOINT_FRACTION))
    return int(min(max(s, 1), _MAX_SUBPOINTS_PER_SIDE))


def _split_1d(centre: np.ndarray, width: np.ndarray, cell_m: float):
    """Split intervals ``centre +- width/2`` (each at most one cell wide) over cells of ``cell_m``:
    (first cell index, fraction of the interval in it); the rest lies in the next cell."""
    low = centre - 0.5 * width
    first = np.floor(low / cell_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        in_first = np.clip(((first + 1.0) * cell_m - low) / width, 0.0, 1.0)
    # A zero-width interval is a point: all of it in the cell holding it.
    point = ~(width > 0)
    first = np.where(point, np.floor(centre / cell_m), first)
    in_first = np.where(point, 1.0, in_first)
    return first, in_first


def _resample(people: np.ndarray, georef: _Georef, window: _Window, region: Region) -> np.ndarray:
    """Spread the window's people over the region's cells, conserving them; rows south to north.

    Each source cell becomes ``s x s`` sub-cells. A sub-cell is placed in the region frame at its
    bilinearly interpolated centre, as a box as wide as its column step in x and as tall as its
    row step in y, and its ``people / s²`` are split over the (at most 2 x 2) target cells by the
    box's overlap with each, so a target cell's share is right to the sub-cell's deviation from a
    box (second order in the grid's rotation against the region frame) instead of to a whole
    sub-point. Shares falling outside the square are dropped.
    """
    rows, cols = region.grid_shape
    cell_m = region.cell_m
    grid_total = np.zeros(rows * cols)
    nr, nc = people.shape
    if nr == 0 or nc == 0 or not np.any(people > 0):
        return grid_total.reshape(rows, cols)

    # Corners of every window cell, projected into the region frame: shape (nr + 1, nc + 1).
    edge_x = georef.x0 + (window.c0 + np.arange(nc + 1)) * georef.dx
    edge_y = georef.y0 + (window.r0 + np.arange(nr + 1)) * georef.dy
    src_x, src_y = np.meshgrid(edge_x, edge_y)
    to_region = pyproj.Transformer.from_crs(georef.crs, pyproj.CRS(region.crs), always_xy=True)
    fx, fy = to_region.transform(src_x, src_y)
    fx = np.asarray(fx, float) - region.origin[0]
    fy = np.asarray(fy, float) - region.origin[1]

    s = _subpoints_per_side(fx, fy, cell_m)
    frac = (np.arange(s) + 0.5) / s
    u = frac[None, None, :]  # position along the cell's columns
    v = frac[None, :, None]  # position along the cell's rows
    w00, w01, w10, w11 = (1 - u) * (1 - v), u * (1 - v), (1 - u) * v, u * v

    rr, cc = np.nonzero(people > 0)
    ok = np.ones(rr.size, bool)
    for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):
        ok &= np.isfinite(fx[rr + dr, cc + dc]) & np.isfinite(fy[rr + dr, cc + dc])
    rr, cc = rr[ok], cc[ok]  # corners off the projection's domain: nowhere near the region
    batch = max(1, _BATCH_SUBPOINTS // (s * s))
    for start in range(0, rr.size, batch):
        r, c = rr[start:start + batch], cc[start:start + batch]
        corner = {(dr, dc): (fx[r + dr, c + dc][:, None, None], fy[r + dr, c + dc][:, None, None])
                  for dr in (0, 1) for dc in (0, 1)}
        x = (corner[0, 0][0] * w00 + corner[0, 1][0] * w01
             + corner[1, 0][0] * w10 + corner[1, 1][0] * w11)
        y = (corner[0, 0][1] * w00 + corner[0, 1][1] * w01
             + corner[1, 0][1] * w10 + corner[1, 1][1] * w11)
        # Sub-cell extents: x-extent of its step along the columns, y-extent along the rows.
        width = np.abs(0.5 * ((corner[0, 1][0] - corner[0, 0][0])
                              + (corner[1, 1][0] - corner[1, 0][0]))) / s
        height = np.abs(0.5 * ((corner[1, 0][1] - corner[0, 0][1])
                               + (corner[1, 1][1] - corner[0, 1][1]))) / s
        # Beyond the cap on s (source cells > 64 target cells) a sub-cell can be wider than a
        # target cell; it then goes whole to the cell holding its centre.
        width = np.where(width <= cell_m, width, 0.0)
        height = np.where(height <= cell_m, height, 0.0)
        col, in_col = _split_1d(x, np.broadcast_to(width, x.shape), cell_m)
        row, in_row = _split_1d(y, np.broadcast_to(height, y.shape), cell_m)
        share = np.broadcast_to((people[r, c] / (s * s))[:, None, None], x.shape)
        for dr, part_r in ((0, in_row), (1, 1.0 - in_row)):
            for dc, part_c in ((0, in_col), (1, 1.0 - in_col)):
                i, j = row + dr, col + dc
                keep = (i >= 0) & (i < rows) & (j >= 0) & (j < cols) & (part_r * part_c > 0)
                flat = i[keep].astype(np.int64) * cols + j[keep].astype(np.int64)
                grid_total += np.bincount(flat, weights=(share * part_r * part_c)[keep],
                                          minlength=rows * cols)
    return grid_total.reshape(rows, cols)


# ---------------------------------------------------------------------------------------------
# GeoTIFF.


def _read_geotiff(path: Path, region: Region, override: pyproj.CRS | None):
    try:
        tif = tifffile.TiffFile(path)
    except (tifffile.TiffFileError, ValueError, OSError) as exc:
        raise InputError(f"not a readable TIFF file ({exc})", file=path) from None
    with tif:
        if len(tif.pages) == 0:
            raise InputError("TIFF file has no image", file=path)
        page = tif.pages[0]
        if page.samplesperpixel != 1 or page.imagedepth != 1:
            raise InputError(f"expected a single-band raster, found {page.samplesperpixel} "
                             f"samples per pixel", file=path)
        if page.dtype is None:
            raise InputError("unsupported TIFF sample format", file=path)
        georef = _geotiff_georef(page, path, override)
        window = _window_over_region(georef, region, path)
        values = _read_tiff_window(tif, page, window, path)
        nodata = _geotiff_nodata(page, path)
    return _people_from_values(values, nodata), georef, window


def _tag_value(page, code: int):
    tag = page.tags.get(code)
    return None if tag is None else tag.value


def _geotiff_georef(page, path: Path, override: pyproj.CRS | None) -> _Georef:
    nrows, ncols = int(page.imagelength), int(page.imagewidth)
    scale = _tag_value(page, _TAG_PIXEL_SCALE)
    tiepoint = _tag_value(page, _TAG_TIEPOINT)
    matrix = _tag_value(page, _TAG_TRANSFORMATION)
    if matrix is not None:
        m = np.asarray(matrix, float).ravel()
        if m.size != 16:
            raise InputError("must hold 16 numbers", file=path, key="ModelTransformationTag",
                             value=tuple(m.tolist()))
        if m[1] != 0.0 or m[4] != 0.0:
            raise InputError("rotated or sheared rasters are not supported (only "
                             "axis-aligned ones)", file=path, key="ModelTransformationTag",
                             value=tuple(m.tolist()))
        dx, dy, x0, y0 = float(m[0]), float(m[5]), float(m[3]), float(m[7])
    elif scale is not None and tiepoint is not None:
        sc = np.asarray(scale, float).ravel()
        tp = np.asarray(tiepoint, float).ravel()
        if sc.size < 2 or tp.size < 6:
            raise InputError("ModelPixelScaleTag needs 3 numbers and ModelTiepointTag 6",
                             file=path, key="ModelTiepointTag", value=tuple(tp.tolist()))
        # Model x = X + (i - I) * Sx, y = Y - (j - J) * Sy for raster position (i, j).
        dx, dy = float(sc[0]), -float(sc[1])
        x0, y0 = float(tp[3] - tp[0] * dx), float(tp[4] - tp[1] * dy)
    else:
        raise InputError("GeoTIFF has no georeferencing tags (ModelPixelScaleTag with "
                         "ModelTiepointTag, or ModelTransformationTag)", file=path)
    if not all(math.isfinite(v) for v in (dx, dy, x0, y0)) or dx == 0.0 or dy == 0.0:
        raise InputError(f"degenerate georeferencing (cell size {dx} x {dy}, origin "
                         f"{x0}, {y0})", file=path)

    keys = _geokeys(page, path)
    if keys.get(_KEY_RASTER_TYPE, _RASTER_PIXEL_IS_AREA) == _RASTER_PIXEL_IS_POINT:
        # Raster position (0, 0) is the centre of the first cell, not its corner.
        x0, y0 = x0 - 0.5 * dx, y0 - 0.5 * dy
    crs = override if override is not None else _geotiff_crs(keys, path)
    return _Georef(nrows, ncols, x0, y0, dx, dy, crs)


def _geokeys(page, path: Path) -> dict[int, object]:
    """GeoKeyDirectoryTag -> {key id: value}; short values inline, others from the param tags."""
    directory = _tag_value(page, _TAG_GEOKEY_DIRECTORY)
    if directory is None:
        return {}
    d = [int(v) for v in np.asarray(directory).ravel()]
    if len(d) < 4 or len(d) < 4 + 4 * d[3]:
        raise InputError("truncated GeoKeyDirectoryTag", file=path, key="GeoKeyDirectoryTag",
                         value=tuple(d[:8]))
    doubles = _tag_value(page, _TAG_GEO_DOUBLE_PARAMS)
    ascii_params = _tag_value(page, _TAG_GEO_ASCII_PARAMS)
    keys: dict[int, object] = {}
    for k in range(d[3]):
        key, location, count, offset = d[4 + 4 * k: 8 + 4 * k]
        if location == 0:
            keys[key] = offset
        elif location == _TAG_GEO_DOUBLE_PARAMS and doubles is not None:
            values = np.asarray(doubles, float).ravel()[offset:offset + count]
            keys[key] = float(values[0]) if count == 1 and values.size else tuple(values)
        elif location == _TAG_GEO_ASCII_PARAMS and isinstance(ascii_params, str):
            keys[key] = ascii_params[offset:offset + count].rstrip("|\x00")
    return keys


def _geotiff_crs(keys: dict[int, object], path: Path) -> pyproj.CRS:
    if not keys:
        raise InputError("GeoTIFF has no GeoKeyDirectoryTag, so its CRS is unknown (pass crs=)",
                         file=path)
    model = keys.get(_KEY_MODEL_TYPE)
    if model is None:
        model = _MODEL_PROJECTED if _KEY_PROJECTED_TYPE in keys else _MODEL_GEOGRAPHIC
    if model == _MODEL_PROJECTED:
        key, name = _KEY_PROJECTED_TYPE, "ProjectedCSTypeGeoKey"
    elif model == _MODEL_GEOGRAPHIC:
        key, name = _KEY_GEOGRAPHIC_TYPE, "GeographicTypeGeoKey"
        if key not in keys:
            return pyproj.CRS.from_epsg(4326)
    else:
        raise InputError("only projected (1) and geographic (2) models are supported", file=path,
                         key="GTModelTypeGeoKey", value=model)
    code = keys.get(key)
    if not isinstance(code, int) or code == _USER_DEFINED:
        raise InputError("unknown CRS: no EPSG code (user-defined CRSs are not read; pass crs=)",
                         file=path, key=name, value=code)
    try:
        return pyproj.CRS.from_epsg(code)
    except pyproj.exceptions.CRSError:
        raise InputError("unknown CRS: not an EPSG code pyproj knows", file=path, key=name,
                         value=code) from None


def _geotiff_nodata(page, path: Path) -> float | None:
    text = _tag_value(page, _TAG_GDAL_NODATA)
    if text is None:
        return None
    text = str(text).strip().strip("\x00").strip()
    try:
        return float(text)
    except ValueError:
        raise InputError("not a number", file=path, key="GDAL_NODATA", value=text) from None


def _read_tiff_window(tif, page, window: _Window, path: Path) -> np.ndarray:
    """Only the window's cells: a memory map of uncompressed data, else just the strips/tiles
    that intersect it, decoded one at a time."""
    r0, r1, c0, c1 = window.r0, window.r1, window.c0, window.c1
    try:
        if page.is_memmappable:
            image = page.asarray(out="memmap")
            try:
                return np.array(image.reshape(page.imagelength, page.imagewidth)[r0:r1, c0:c1])
            finally:
                del image
        out = np.zeros((r1 - r0, c1 - c0), dtype=page.dtype)
        if page.is_tiled:
            seg_rows, seg_cols = int(page.tilelength), int(page.tilewidth)
        else:
            seg_rows, seg_cols = int(page.rowsperstrip), int(page.imagewidth)
        across = math.ceil(page.imagewidth / seg_cols)
        indices = [tr * across + tc
                   for tr in range(r0 // seg_rows, (r1 - 1) // seg_rows + 1)
                   for tc in range(c0 // seg_cols, (c1 - 1) // seg_cols + 1)]
        offsets = [page.dataoffsets[i] for i in indices]
        counts = [page.databytecounts[i] for i in indices]
        for data, index in tif.filehandle.read_segments(offsets, counts, indices=indices,
                                                        sort=True, flat=True):
            segment, (_, _, top, left, _), _ = page.decode(data, index)
            if segment is None:
                continue  # an empty segment: no data written there
            segment = segment.reshape(segment.shape[1], segment.shape[2])
            rows = slice(max(top, r0), min(top + segment.shape[0], r1, page.imagelength))
            cols = slice(max(left, c0), min(left + segment.shape[1], c1, page.imagewidth))
            if rows.start < rows.stop and cols.start < cols.stop:
                out[rows.start - r0:rows.stop - r0, cols.start - c0:cols.stop - c0] = segment[
                    rows.start - top:rows.stop - top, cols.start - left:cols.stop - left]
        return out
    except (ValueError, NotImplementedError, ImportError, KeyError, IndexError) as exc:
        compression = getattr(page.compression, "name", page.compression)
        raise InputError(f"cannot decode the image data (compression {compression}: {exc}; "
                         "LZW and most other codecs need the imagecodecs package)",
                         file=path) from None


# ---------------------------------------------------------------------------------------------
# ESRI ASCII grid.


def _read_ascii_grid(path: Path, region: Region, override: pyproj.CRS | None):
    with path.open("rb") as fh:
        header, first_row, line_no = _ascii_header(fh, path)
        georef = _ascii_georef(header, path, override)
        window = _window_over_region(georef, region, path)
        values = _ascii_rows(fh, first_row, line_no, georef, window, path)
    return _people_from_values(values, header.get("nodata_value", -9999.0)), georef, window


def _is_number(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _ascii_header(fh, path: Path) -> tuple[dict[str, float | int], bytes | None, int]:
    """Header ``key value`` lines up to the first data row; returns (header, that row, its line)."""
    header: dict[str, float | int] = {}
    line_no = 0
    first_row = None
    for raw in fh:
        line_no += 1
        tokens = raw.split()
        if not tokens:
            continue
        if _is_number(tokens[0]):
            first_row = raw
            break
        key = tokens[0].decode("ascii", "replace").lower()
        if key not in _ASCII_KEYS:
            raise InputError(f"unknown header key on line {line_no} (expected "
                             f"{', '.join(sorted(_ASCII_KEYS))})", file=path, key=key,
                             value=b" ".join(tokens[1:]).decode("ascii", "replace"))
        if len(tokens) != 2:
            raise InputError("header line needs exactly one value", file=path, key=key,
                             value=b" ".join(tokens[1:]).decode("ascii", "replace"))
        text = tokens[1].decode("ascii", "replace")
        try:
            value = float(text)
        except ValueError:
            raise InputError("not a number", file=path, key=key, value=text) from None
        if _ASCII_KEYS[key] is int:
            if not (value.is_integer() and value >= 1):
                raise InputError("must be a whole number >= 1", file=path, key=key, value=text)
            value = int(value)
        elif not math.isfinite(value):
            raise InputError("must be finite", file=path, key=key, value=text)
        if key in header:
            raise InputError("header key given twice", file=path, key=key, value=text)
        header[key] = value
    return header, first_row, line_no


def _ascii_georef(header: dict, path: Path, override: pyproj.CRS | None) -> _Georef:
    for key in ("ncols", "nrows"):
        if key not in header:
            raise InputError("missing header key", file=path, key=key, value=None)
    if "cellsize" in header:
        dx = dy = header["cellsize"]
        key = "cellsize"
    elif "dx" in header and "dy" in header:
        dx, dy = header["dx"], header["dy"]
        key = "dx"
    else:
        raise InputError("missing header key (or both dx and dy)", file=path, key="cellsize",
                         value=None)
    for name, size in ((key, dx), ("dy", dy)):
        if not size > 0:
            raise InputError("must be > 0", file=path, key=name, value=size)
    nrows, ncols = header["nrows"], header["ncols"]
    if "xllcorner" in header:
        x_west = header["xllcorner"]
    elif "xllcenter" in header:
        x_west = header["xllcenter"] - 0.5 * dx
    else:
        raise InputError("missing header key (or xllcenter)", file=path, key="xllcorner",
                         value=None)
    if "yllcorner" in header:
        y_south = header["yllcorner"]
    elif "yllcenter" in header:
        y_south = header["yllcenter"] - 0.5 * dy
    else:
        raise InputError("missing header key (or yllcenter)", file=path, key="yllcorner",
                         value=None)
    if override is not None:
        crs = override
    else:
        prj = path.with_suffix(".prj")
        if not prj.is_file():
            prj = path.with_suffix(".PRJ")
        if prj.is_file():
            text = prj.read_text(encoding="utf-8", errors="replace").strip()
            try:
                crs = pyproj.CRS.from_user_input(text)
            except pyproj.exceptions.CRSError:
                raise InputError("unknown CRS: not WKT that pyproj understands",
                                 file=prj) from None
        else:
            crs = pyproj.CRS.from_epsg(4326)
    # Row 0 of the file is the northern edge.
    return _Georef(nrows, ncols, x_west, y_south + nrows * dy, dx, -dy, crs)


def _ascii_rows(fh, first_row: bytes | None, line_no: int, georef: _Georef, window: _Window,
                path: Path) -> np.ndarray:
    """Parse rows ``r0:r1`` (keeping the window's columns); rows before are skipped unparsed,
    rows after are not read at all unless the window reaches the last row."""
    out = np.empty((window.r1 - window.r0, window.c1 - window.c0))

    head = [] if first_row is None else [(line_no, first_row)]
    row = 0
    for number, raw in itertools.chain(head, enumerate(fh, start=line_no + 1)):
        if row >= window.r1 and row < georef.nrows:
            break
        if raw.isspace():
            continue
        if row >= georef.nrows:
            raise InputError(f"more data rows than the header's nrows (line {number})",
                             file=path, key="nrows", value=georef.nrows)
        if row >= window.r0:
            tokens = raw.split()
            if len(tokens) != georef.ncols:
                raise InputError(f"data row {row + 1} (line {number}) has {len(tokens)} values",
                                 file=path, key="ncols", value=georef.ncols)
            try:
                # The whole row is parsed, so a bad value anywhere in it is caught.
                out[row - window.r0] = np.array(tokens, dtype=np.float64)[window.c0:window.c1]
            except ValueError:
                raise InputError(f"data row {row + 1} (line {number}) holds a value that is "
                                 "not a number", file=path) from None
        row += 1
    if row < window.r1:
        raise InputError(f"only {row} data rows", file=path, key="nrows", value=georef.nrows)
    return out
