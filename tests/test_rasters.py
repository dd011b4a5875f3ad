"""The population-raster loader: GeoTIFF and ESRI ASCII grids resampled onto a region, conserving
people, cross-checked against an exact area-overlap reference computed with shapely."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyproj
import pytest
import shapely
import tifffile

from atnp_sumo.errors import InputError
from atnp_sumo.maps.rasters import load_population_raster
from atnp_sumo.maps.regions import load_region

GPW_NODATA = -3.40282306073709653e38  # what GPWv4 stores over water

# A lon/lat raster of 0.01-degree cells that holds the whole NYC square with room to spare.
WEST, NORTH, DEG = -74.30, 40.98, 0.01
ROWS, COLS = 53, 70


@pytest.fixture(scope="module")
def nyc():
    return load_region("nyc")


@pytest.fixture(scope="module")
def counts():
    """Known people per source cell: whole numbers, so float32 and text hold them exactly."""
    rng = np.random.default_rng(20240611)
    return rng.integers(0, 1000, (ROWS, COLS)).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Writers for the test rasters.


def geokeys(*, projected: bool, epsg: int | None, pixel_is_point: bool = False,
            model: int | None = None) -> tuple[int, ...]:
    keys = [(1024, model if model is not None else (1 if projected else 2)),
            (1025, 2 if pixel_is_point else 1)]
    if epsg is not None:
        keys.append((3072 if projected else 2048, epsg))
    flat = [1, 1, 0, len(keys)]
    for key, value in keys:
        flat += [key, 0, 1, value]
    return tuple(flat)


def write_geotiff(path: Path, data: np.ndarray, *, west: float, north: float, dx: float,
                  dy: float, epsg: int | None = 4326, projected: bool = False,
                  pixel_is_point: bool = False, use_matrix: bool = False,
                  nodata: str | None = None, keys: tuple[int, ...] | None = None,
                  georeferenced: bool = True, **imwrite) -> Path:
    """A north-up GeoTIFF whose cell (0, 0) has its north-west corner at (west, north)."""
    tags = []
    if georeferenced:
        # PixelIsPoint: raster position (0, 0) is the first cell's centre.
        tx, ty = (west + dx / 2, north - dy / 2) if pixel_is_point else (west, north)
        if use_matrix:
            matrix = (dx, 0.0, 0.0, tx, 0.0, -dy, 0.0, ty, 0, 0, 0, 0, 0, 0, 0, 1.0)
            tags.append((34264, 12, 16, matrix, True))
        else:
            tags.append((33550, 12, 3, (dx, dy, 0.0), True))
            tags.append((33922, 12, 6, (0.0, 0.0, 0.0, tx, ty, 0.0), True))
    if keys is None:
        keys = geokeys(projected=projected, epsg=epsg, pixel_is_point=pixel_is_point)
    if keys:
        tags.append((34735, 3, len(keys), keys, True))
    if nodata is not None:
        tags.append((42113, 2, 0, nodata, True))
    tifffile.imwrite(path, data, extratags=tags, metadata=None, **imwrite)
    return path


def write_ascii(path: Path, data: np.ndarray, *, west: float, south: float, cellsize: float,
                nodata: float | None = -9999, centre: bool = False, upper: bool = False,
                dxdy: bool = False, prj: str | None = None) -> Path:
    rows, cols = data.shape
    header = [("ncols", cols), ("nrows", rows)]
    if centre:
        header += [("xllcenter", west + cellsize / 2), ("yllcenter", south + cellsize / 2)]
    else:
        header += [("xllcorner", west), ("yllcorner", south)]
    header += [("dx", cellsize), ("dy", cellsize)] if dxdy else [("cellsize", cellsize)]
    if nodata is not None:
        header.append(("NODATA_value", nodata))
    lines = [f"{key.upper() if upper else key} {value!r}" for key, value in header]
    lines += [" ".join(f"{v:g}" for v in row) for row in np.asarray(data, np.float64)]
    path.write_text("\n".join(lines) + "\n")
    if prj is not None:
        path.with_suffix(".prj").write_text(prj)
    return path


def nyc_geotiff(path: Path, data: np.ndarray, **kwargs) -> Path:
    return write_geotiff(path, data, west=WEST, north=NORTH, dx=DEG, dy=DEG, **kwargs)


def nyc_ascii(path: Path, data: np.ndarray, **kwargs) -> Path:
    return write_ascii(path, data, west=WEST, south=NORTH - ROWS * DEG, cellsize=DEG, **kwargs)


# ---------------------------------------------------------------------------------------------
# The independent reference: exact area overlaps of every source cell with every target cell.


def exact_reference(people, x_edges, y_edges, to_frame, region, densify=9):
    """Target-cell people when each source cell's people are spread uniformly over its area.

    Source cell (r, c) spans x_edges[c:c+2] x y_edges[r:r+2] in its CRS; ``to_frame`` maps source
    coordinates to the region frame. Each cell outline (edges densified so the projected curve is
    followed) is intersected with every target cell its bounding box touches.
    """
    t = np.linspace(0.0, 1.0, densify)
    polygons, owners = [], []
    for r in range(people.shape[0]):
        for c in range(people.shape[1]):
            if people[r, c] <= 0:
                continue
            x_lo, x_hi = x_edges[c], x_edges[c + 1]
            y_lo, y_hi = y_edges[r], y_edges[r + 1]
            xs = np.concatenate([x_lo + t * (x_hi - x_lo), np.full(densify, x_hi),
                                 x_hi - t * (x_hi - x_lo), np.full(densify, x_lo)])
            ys = np.concatenate([np.full(densify, y_lo), y_lo + t * (y_hi - y_lo),
                                 np.full(densify, y_hi), y_hi - t * (y_hi - y_lo)])
            fx, fy = to_frame(xs, ys)
            polygons.append(shapely.Polygon(np.column_stack([fx, fy])))
            owners.append((r, c))
    polygons = np.array(polygons)
    owners = np.array(owners)
    n, cell = region.cells_per_side, region.cell_m
    bounds = shapely.bounds(polygons)
    lo = np.clip(np.floor(bounds[:, :2] / cell).astype(int), 0, n - 1)
    hi = np.clip(np.floor(bounds[:, 2:] / cell).astype(int), 0, n - 1)
    pick, rows, cols = [], [], []
    for k in range(len(polygons)):
        rr, cc = np.meshgrid(np.arange(lo[k, 1], hi[k, 1] + 1), np.arange(lo[k, 0], hi[k, 0] + 1),
                             indexing="ij")
        pick.append(np.full(rr.size, k))
        rows.append(rr.ravel())
        cols.append(cc.ravel())
    pick, rows, cols = np.concatenate(pick), np.concatenate(rows), np.concatenate(cols)
    boxes = shapely.box(cols * cell, rows * cell, (cols + 1) * cell, (rows + 1) * cell)
    share = shapely.area(shapely.intersection(polygons[pick], boxes)) / shapely.area(
        polygons[pick])
    ref = np.zeros((n, n))
    np.add.at(ref, (rows, cols), people[owners[pick, 0], owners[pick, 1]] * share)
    return ref


@pytest.fixture(scope="module")
def lonlat_reference(nyc, counts):
    x_edges = WEST + DEG * np.arange(COLS + 1)
    y_edges = NORTH - DEG * np.arange(ROWS + 1)  # row 0 is the north edge
    return exact_reference(counts.astype(np.float64), x_edges, y_edges, nyc.to_xy, nyc)


@pytest.fixture(scope="module")
def lonlat_grid(nyc, counts, tmp_path_factory):
    """The plain (uncompressed, PixelIsArea, tiepoint + scale) GeoTIFF, loaded once."""
    path = nyc_geotiff(tmp_path_factory.mktemp("plain") / "gpw_like.tif", counts)
    return load_population_raster(path, nyc)


# ---------------------------------------------------------------------------------------------
# Conservation and placement.


def test_lonlat_geotiff_grid_shape_and_metadata(nyc, lonlat_grid):
    assert lonlat_grid.shape == (nyc.cells_per_side, nyc.cells_per_side)
    assert lonlat_grid.cell_m == nyc.cell_m
    assert (lonlat_grid.x0, lonlat_grid.y0) == (0.0, 0.0)
    assert lonlat_grid.crs == nyc.crs
    assert "gpw_like.tif" in lonlat_grid.source


def test_lonlat_geotiff_conserves_in_region_people(lonlat_grid, lonlat_reference):
    """The total matches the exact in-region total (people x area fraction inside the square).

    Only the ~170 source cells the square's edges cut can differ from the reference, and only by
    how well each sub-cell's axis-aligned box stands for its true, ~0.7 degree rotated footprint
    (a second-order effect); 0.1 % is therefore generous, and well inside the 1 % required.
    A centre-in-the-square count would not do as the reference: with 1 km cells it is off by up
    to half a row of cells per edge (for this raster 1.05 %), whatever the loader does.
    """
    exact = lonlat_reference.sum()
    assert exact > 5e5  # the square really holds most of the raster's ~1700 in-region cells
    assert lonlat_grid.total == pytest.approx(exact, rel=1e-3)


def test_lonlat_geotiff_matches_exact_overlap_cell_by_cell(lonlat_grid, lonlat_reference):
    """Each target cell gets the area-weighted share of every source cell overlapping it.

    A point-sampled supersampling would misplace several per cent of each cell's people (about a
    sub-point row's worth); the overlap split leaves only the sub-cells' deviation from boxes
    (measured 3e-5 of the people; 30x that allowed).
    """
    error = np.abs(lonlat_grid.people - lonlat_reference)
    assert error.sum() <= 1e-3 * lonlat_reference.sum()
    assert error.max() <= 2e-3 * lonlat_reference.max()


def _hot_cell(nyc):
    """A source cell whose centre lies well inside one target cell, >= 150 m from its edges."""
    rows, cols = np.meshgrid(np.arange(ROWS), np.arange(COLS), indexing="ij")
    x, y = nyc.to_xy(WEST + (cols + 0.5) * DEG, NORTH - (rows + 0.5) * DEG)
    off_x, off_y = np.mod(x, nyc.cell_m), np.mod(y, nyc.cell_m)
    good = (nyc.contains(x, y) & (x > 2000) & (x < nyc.side_m - 2000) & (y > 2000)
            & (y < nyc.side_m - 2000) & (off_x > 150) & (off_x < nyc.cell_m - 150)
            & (off_y > 150) & (off_y < nyc.cell_m - 150))
    r, c = np.argwhere(good)[len(np.argwhere(good)) // 2]
    return int(r), int(c), float(x[r, c]), float(y[r, c])


def test_single_hot_cell_lands_in_the_cell_holding_its_centre(nyc, tmp_path):
    r, c, x, y = _hot_cell(nyc)
    data = np.zeros((ROWS, COLS), np.float32)
    data[r, c] = 5000.0
    grid = load_population_raster(nyc_geotiff(tmp_path / "hot.tif", data), nyc)
    assert grid.total == pytest.approx(5000.0, rel=1e-12)
    row, col = (int(v) for v in grid.cell_of(x, y))
    assert np.unravel_index(np.argmax(grid.people), grid.shape) == (row, col)
    # Nothing lands outside the target cells the source cell's footprint touches.
    lon = WEST + DEG * np.array([c, c + 1, c, c + 1])
    lat = NORTH - DEG * np.array([r, r, r + 1, r + 1])
    fx, fy = nyc.to_xy(lon, lat)
    rows, cols = np.nonzero(grid.people)
    assert rows.min() >= np.floor(fy.min() / nyc.cell_m)
    assert rows.max() <= np.floor(fy.max() / nyc.cell_m)
    assert cols.min() >= np.floor(fx.min() / nyc.cell_m)
    assert cols.max() <= np.floor(fx.max() / nyc.cell_m)


def test_projected_geotiff_in_region_crs_is_exact(nyc, tmp_path):
    """250 m cells in EPSG:32618 itself, offset from the region grid: the exact result is a pair
    of 1-D overlap matrices (people @ overlaps), which the loader must reproduce to rounding."""
    cell = 250.0
    west = nyc.origin[0] - 1234.5
    north = nyc.origin[1] + nyc.side_m + 987.25
    cols = int(np.ceil((nyc.side_m + 2 * 1234.5) / cell)) + 1
    rows = int(np.ceil((nyc.side_m + 2 * 987.25) / cell)) + 1
    rng = np.random.default_rng(7)
    data = rng.integers(0, 50, (rows, cols)).astype(np.float32)
    path = write_geotiff(tmp_path / "utm.tif", data, west=west, north=north, dx=cell, dy=cell,
                         epsg=32618, projected=True)
    grid = load_population_raster(path, nyc)

    def overlaps(source_lo):
        # (source cells) x (target cells): length of overlap / source cell length.
        s_lo = source_lo[:, None]
        t_lo = (np.arange(nyc.cells_per_side) * nyc.cell_m)[None, :]
        inter = np.minimum(s_lo + cell, t_lo + nyc.cell_m) - np.maximum(s_lo, t_lo)
        return np.clip(inter, 0.0, None) / cell

    wx = overlaps(west - nyc.origin[0] + cell * np.arange(cols))
    # Source row r spans frame y from (north - (r+1)*cell) - origin_y upwards.
    wy = overlaps(north - nyc.origin[1] - cell * (np.arange(rows) + 1))
    expected = wy.T @ data.astype(np.float64) @ wx
    assert expected.sum() > 0.9 * data.sum() * (nyc.side_m / (cols * cell)) ** 2
    np.testing.assert_allclose(grid.people, expected, rtol=0, atol=1e-9 * expected.max())


def test_projected_geotiff_in_another_crs_conserves(nyc, tmp_path):
    """500 m cells in the neighbouring UTM zone (EPSG:32617), so the grid is rotated ~4 degrees
    against the region frame: the exact overlap result still, to the sub-cells' box approximation
    (measured 2e-4 of the people misplaced; 10x that allowed)."""
    to17 = pyproj.Transformer.from_crs(nyc.crs, "EPSG:32617", always_xy=True)
    to_frame17 = pyproj.Transformer.from_crs("EPSG:32617", nyc.crs, always_xy=True)
    ox, oy = to17.transform(nyc.origin[0] + np.array([0, nyc.side_m, 0, nyc.side_m]),
                            nyc.origin[1] + np.array([0, 0, nyc.side_m, nyc.side_m]))
    cell = 500.0
    west, north = np.floor(min(ox) / cell) * cell - 1500, np.ceil(max(oy) / cell) * cell + 1500
    cols = int((np.ceil(max(ox) / cell) * cell + 1500 - west) / cell)
    rows = int((north - (np.floor(min(oy) / cell) * cell - 1500)) / cell)
    data = np.random.default_rng(3).integers(0, 100, (rows, cols)).astype(np.float32)
    path = write_geotiff(tmp_path / "utm17.tif", data, west=west, north=north, dx=cell, dy=cell,
                         epsg=32617, projected=True)
    grid = load_population_raster(path, nyc)

    def to_frame(x, y):
        fx, fy = to_frame17.transform(x, y)
        return np.asarray(fx) - nyc.origin[0], np.asarray(fy) - nyc.origin[1]

    ref = exact_reference(data.astype(np.float64), west + cell * np.arange(cols + 1),
                          north - cell * np.arange(rows + 1), to_frame, nyc, densify=2)
    assert grid.total == pytest.approx(ref.sum(), rel=1e-3)
    assert np.abs(grid.people - ref).sum() <= 2e-3 * ref.sum()


# ---------------------------------------------------------------------------------------------
# The two formats and the GeoTIFF variants agree.


@pytest.mark.parametrize("variant", [
    {},
    {"centre": True},
    {"upper": True, "dxdy": True},
    {"prj": pyproj.CRS.from_epsg(4326).to_wkt("WKT1_ESRI")},
])
def test_ascii_grid_gives_the_same_grid_as_geotiff(nyc, counts, lonlat_grid, tmp_path, variant):
    grid = load_population_raster(nyc_ascii(tmp_path / "gpw_like.asc", counts, **variant), nyc)
    np.testing.assert_allclose(grid.people, lonlat_grid.people, rtol=0,
                               atol=1e-9 * lonlat_grid.people.max())
    assert "gpw_like.asc" in grid.source


@pytest.mark.parametrize("variant", [
    {"pixel_is_point": True},
    {"use_matrix": True},
    {"use_matrix": True, "pixel_is_point": True},
    {"compression": "zlib", "tile": (16, 16)},
    {"compression": "zlib", "rowsperstrip": 5},
    {"keys": geokeys(projected=False, epsg=None)},  # geographic without a code: EPSG:4326
])
def test_geotiff_variants_give_the_same_grid(nyc, counts, lonlat_grid, tmp_path, variant):
    grid = load_population_raster(nyc_geotiff(tmp_path / "v.tif", counts, **variant), nyc)
    np.testing.assert_allclose(grid.people, lonlat_grid.people, rtol=0,
                               atol=1e-9 * lonlat_grid.people.max())


def test_windowed_reading_of_a_large_raster(nyc, counts, lonlat_grid, tmp_path):
    """A raster much larger than the region, with the region off its corner: the compressed
    tiles/strips read selectively give the same as the memory-mapped plain file, and the same as
    the small raster embedded in it."""
    pad_w, pad_n, pad_e, pad_s = 83, 41, 57, 66
    big = np.zeros((ROWS + pad_n + pad_s, COLS + pad_w + pad_e), np.float32)
    big[pad_n:pad_n + ROWS, pad_w:pad_w + COLS] = counts
    kwargs = {"west": WEST - pad_w * DEG, "north": NORTH + pad_n * DEG, "dx": DEG, "dy": DEG}
    for name, extra in [("plain", {}), ("tiled", {"compression": "zlib", "tile": (32, 48)}),
                        ("strips", {"compression": "zlib", "rowsperstrip": 7})]:
        grid = load_population_raster(write_geotiff(tmp_path / f"{name}.tif", big, **kwargs,
                                                    **extra), nyc)
        np.testing.assert_allclose(grid.people, lonlat_grid.people, rtol=0,
                                   atol=1e-6 * lonlat_grid.people.max(), err_msg=name)


def test_crs_argument_overrides_the_file(nyc, counts, lonlat_grid, tmp_path):
    bare = nyc_geotiff(tmp_path / "bare.tif", counts, keys=())
    with pytest.raises(InputError, match="CRS"):
        load_population_raster(bare, nyc)
    grid = load_population_raster(bare, nyc, crs="EPSG:4326")
    np.testing.assert_allclose(grid.people, lonlat_grid.people, rtol=0, atol=1e-6)
    # An ASCII grid whose sidecar claims a projected CRS is read as lon/lat when told so.
    asc = nyc_ascii(tmp_path / "wrong.asc", counts,
                    prj=pyproj.CRS.from_epsg(32618).to_wkt())
    grid = load_population_raster(asc, nyc, crs=pyproj.CRS.from_epsg(4326))
    np.testing.assert_allclose(grid.people, lonlat_grid.people, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Nodata.


def _with_holes(counts, value):
    holes = np.zeros(counts.shape, bool)
    holes[10:20, 20:45] = True
    holes[30, :] = True
    data = counts.copy()
    data[holes] = value
    cleared = counts.copy()
    cleared[holes] = 0.0
    return data, cleared


@pytest.mark.parametrize("value, tag", [
    (GPW_NODATA, "-3.40282306073709653e+38"),  # GPWv4: tag and a negative value
    (GPW_NODATA, None),  # negative values are nodata even without the tag
    (1e20, "1e+20"),  # a positive sentinel, known only from the tag
    (np.nan, "nan"),
    (-1.0, None),
])
def test_geotiff_nodata_counts_as_nobody(nyc, counts, tmp_path, value, tag):
    data, cleared = _with_holes(counts, value)
    got = load_population_raster(nyc_geotiff(tmp_path / "holes.tif", data, nodata=tag), nyc)
    want = load_population_raster(nyc_geotiff(tmp_path / "cleared.tif", cleared), nyc)
    assert want.total > 1e5
    np.testing.assert_allclose(got.people, want.people, rtol=0, atol=1e-9 * want.people.max())


@pytest.mark.parametrize("value", [-9999.0, 99999.0])
def test_ascii_nodata_counts_as_nobody(nyc, counts, tmp_path, value):
    data, cleared = _with_holes(counts, value)
    got = load_population_raster(nyc_ascii(tmp_path / "holes.asc", data, nodata=value), nyc)
    want = load_population_raster(nyc_ascii(tmp_path / "cleared.asc", cleared), nyc)
    assert want.total > 1e5
    np.testing.assert_allclose(got.people, want.people, rtol=0, atol=1e-9 * want.people.max())


# ---------------------------------------------------------------------------------------------
# Bad input: every case an InputError naming the file.


def _raises(path, region, *, key=None, match=None, file=None, **kwargs):
    with pytest.raises(InputError, match=match) as info:
        load_population_raster(path, region, **kwargs)
    assert info.value.file == str(file if file is not None else path)
    assert str(file if file is not None else path) in str(info.value)
    if key is not None:
        assert info.value.key == key
    return info.value


def test_raster_not_overlapping_the_region(nyc, counts, tmp_path):
    paris = {"west": 2.0, "north": 49.2}
    tif = write_geotiff(tmp_path / "paris.tif", counts, dx=DEG, dy=DEG, **paris)
    _raises(tif, nyc, match="does not overlap")
    asc = write_ascii(tmp_path / "paris.asc", counts, west=2.0, south=49.2 - ROWS * DEG,
                      cellsize=DEG)
    _raises(asc, nyc, match="does not overlap")


def test_missing_file_and_unsupported_extension(nyc, tmp_path):
    _raises(tmp_path / "nowhere.tif", nyc, match="not found")
    png = tmp_path / "population.png"
    png.write_bytes(b"\x89PNG\r\n")
    _raises(png, nyc, match="unsupported raster format")


def test_bad_crs_argument(nyc, counts, tmp_path):
    path = nyc_geotiff(tmp_path / "ok.tif", counts)
    _raises(path, nyc, key="crs", match="unknown CRS", crs="EPSG:not-a-code")


def _ascii_text(counts, header_overrides=None, drop=None):
    header = {"ncols": COLS, "nrows": ROWS, "xllcorner": WEST, "yllcorner": NORTH - ROWS * DEG,
              "cellsize": DEG, "NODATA_value": -9999}
    header.update(header_overrides or {})
    lines = [f"{k} {v}" for k, v in header.items() if k != drop]
    lines += [" ".join(f"{v:g}" for v in row) for row in counts]
    return lines


@pytest.mark.parametrize("case, key, match", [
    ("missing nrows", "nrows", "missing header key"),
    ("missing cellsize", "cellsize", "missing header key"),
    ("missing xllcorner", "xllcorner", "missing header key"),
    ("non-numeric ncols", "ncols", "not a number"),
    ("fractional nrows", "nrows", "whole number"),
    ("negative cellsize", "cellsize", "must be > 0"),
    ("unknown key", "projection", "unknown header key"),
    ("short row", "ncols", "has 69 values"),
    ("long row", "ncols", "has 71 values"),
    ("text in a row", None, "not a number"),
    ("too few rows", "nrows", "only 40 data rows"),
])
def test_malformed_ascii_grid(nyc, counts, tmp_path, case, key, match):
    if case.startswith("missing"):
        lines = _ascii_text(counts, drop=key)
    elif case == "non-numeric ncols":
        lines = _ascii_text(counts, {"ncols": "seventy"})
    elif case == "fractional nrows":
        lines = _ascii_text(counts, {"nrows": 52.5})
    elif case == "negative cellsize":
        lines = _ascii_text(counts, {"cellsize": -DEG})
    elif case == "unknown key":
        lines = _ascii_text(counts)
        lines.insert(2, "projection utm")
    else:
        lines = _ascii_text(counts)
        first_row = 6
        if case == "short row":
            lines[first_row + 25] = " ".join(lines[first_row + 25].split()[:-1])
        elif case == "long row":
            lines[first_row + 25] += " 7"
        elif case == "text in a row":
            tokens = lines[first_row + 25].split()
            tokens[3] = "n/a"  # west of the region, still a malformed row
            lines[first_row + 25] = " ".join(tokens)
        elif case == "too few rows":
            lines = lines[:first_row + 40]  # ends inside the region
    path = tmp_path / "bad.asc"
    path.write_text("\n".join(lines) + "\n")
    _raises(path, nyc, key=key, match=match)


def test_ascii_grid_with_more_rows_than_nrows(nyc, tmp_path):
    """Caught when the window runs to the last row (a raster whose south edge is in the region)."""
    south = 40.70
    rows = int(round((NORTH - south) / DEG))
    data = np.ones((rows, COLS))
    path = write_ascii(tmp_path / "long.asc", data, west=WEST, south=south, cellsize=DEG)
    assert load_population_raster(path, nyc).total > 0
    with path.open("a") as fh:
        fh.write(" ".join(["1"] * COLS) + "\n")
    _raises(path, nyc, key="nrows", match="more data rows")


def test_ascii_grid_with_unreadable_prj(nyc, counts, tmp_path):
    path = nyc_ascii(tmp_path / "odd.asc", counts, prj="PROJCS[nonsense")
    _raises(path, nyc, file=path.with_suffix(".prj"), match="unknown CRS")


def test_geotiff_without_georeferencing(nyc, counts, tmp_path):
    path = nyc_geotiff(tmp_path / "plain.tif", counts, georeferenced=False)
    _raises(path, nyc, match="no georeferencing tags")


def test_geotiff_rotated_transformation(nyc, counts, tmp_path):
    path = tmp_path / "rotated.tif"
    matrix = (DEG, 0.001, 0.0, WEST, 0.0, -DEG, 0.0, NORTH, 0, 0, 0, 0, 0, 0, 0, 1.0)
    keys = geokeys(projected=False, epsg=4326)
    tifffile.imwrite(path, counts, metadata=None,
                     extratags=[(34264, 12, 16, matrix, True), (34735, 3, len(keys), keys, True)])
    _raises(path, nyc, key="ModelTransformationTag", match="rotated")


@pytest.mark.parametrize("keys, key", [
    (geokeys(projected=True, epsg=32767), "ProjectedCSTypeGeoKey"),  # user-defined
    (geokeys(projected=True, epsg=None), "ProjectedCSTypeGeoKey"),
    (geokeys(projected=True, epsg=1), "ProjectedCSTypeGeoKey"),  # no such EPSG code
    (geokeys(projected=False, epsg=9999), "GeographicTypeGeoKey"),
    (geokeys(projected=False, epsg=4326, model=3), "GTModelTypeGeoKey"),  # geocentric
])
def test_geotiff_unknown_crs(nyc, counts, tmp_path, keys, key):
    path = nyc_geotiff(tmp_path / "crs.tif", counts, keys=keys)
    _raises(path, nyc, key=key)


def test_not_a_tiff_and_multiband(nyc, counts, tmp_path):
    junk = tmp_path / "junk.tif"
    junk.write_text("ncols 3\n")
    _raises(junk, nyc, match="not a readable TIFF")
    rgb = nyc_geotiff(tmp_path / "rgb.tif", np.stack([counts] * 3, axis=-1),
                      photometric="rgb")
    _raises(rgb, nyc, match="single-band")
