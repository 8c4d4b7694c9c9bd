"""Generate the tiny Nastran test files with pyNastran itself (not part of the test suite).

Run with a throwaway environment, outside the project (pyNastran 1.4.1 needs
numpy < 2, the project needs numpy >= 2)::

    python3.11 -m venv /tmp/pynastran-venv
    /tmp/pynastran-venv/bin/pip install "numpy<2" "pyNastran==1.4.1"
    /tmp/pynastran-venv/bin/python tests/data/nastran/make_files.py

Used here: pyNastran 1.4.1, numpy 1.26.4, Python 3.11.

Model: 10 GRIDs and one SPOINT; coordinate systems CORD2R 1 (in basic),
CORD2C 2 (defined in system 1), CORD2S 3 (in basic); grids placed (CP) and
output (CD) in a mix of systems 0-3. Four "modes" (one rigid-body, three
elastic) with pseudo-random eigenvector components in each grid's CD
system (seeded, rounded to float32).

Files written next to this script:

* ``tiny_small.bdf`` / ``tiny_large.bdf``: ``BDF.write_bdf(size=8 / 16)``
  (small-field and large-field, with continuations).
* ``tiny_free.bdf``: free-field deck, each card's fields from pyNastran's
  ``repr_fields`` printed with pyNastran's ``print_field_8``, comma-joined
  (pyNastran has no free-field writer).
* ``tiny.op2``: ``OP2.write_op2`` of an OUGV1 ``RealEigenvectorArray``
  (``add_modal_case``), components in the CD systems.
* ``tiny_basic.op2``: the same modes in the basic system (see the reference
  below), written by pyNastran as BOUGV1.
* ``tiny.pch``: the OUGV1 data in MSC punch SORT1 layout (``$EIGENVECTOR``,
  ``I10,A8,3E18.6`` + ``-CONT-``), written by this script because pyNastran
  1.4.1 has no punch writer.
* ``tiny_reference.json``: grid ids, basic positions from pyNastran
  (``get_xyz_in_coord(0)``), eigenvalues, and the eigenvectors in basic:
  CD-frame components rotated along the directions of increasing coordinates
  of each CD system, taken by central differences of pyNastran's position
  mapping (``transform_node_to_local`` / ``transform_node_to_global``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyNastran
from pyNastran.bdf.bdf import BDF
from pyNastran.bdf.field_writer_8 import print_field_8
from pyNastran.op2.op2 import OP2, read_op2
from pyNastran.op2.tables.oug.oug_eigenvectors import RealEigenvectorArray

HERE = Path(__file__).resolve().parent
assert pyNastran.__version__ == "1.4.1", pyNastran.__version__


def build_bdf() -> BDF:
    model = BDF(debug=False)
    model.add_cord2r(1, origin=[1.0, 2.0, 3.0], zaxis=[1.5, 2.2, 4.0], xzplane=[2.0, 2.5, 3.1], rid=0)
    model.add_cord2c(2, origin=[0.5, -0.5, 0.0], zaxis=[0.5, -0.5, 1.0], xzplane=[1.5, -0.4, 0.0], rid=1)
    model.add_cord2s(3, origin=[-1.0, 0.0, 2.0], zaxis=[-1.0, 0.3, 3.0], xzplane=[0.0, 0.0, 2.1], rid=0)
    grids = [  # nid, xyz in CP, cp, cd
        (1, [0.0, 0.0, 0.0], 0, 0),
        (2, [1.25, -0.5, 0.75], 0, 1),
        (3, [0.3, 0.4, -0.2], 1, 0),
        (4, [2.0, 30.0, 0.5], 2, 2),
        (5, [1.5, 135.0, -0.25], 2, 1),
        (6, [2.5, 60.0, 45.0], 3, 3),
        (7, [0.8, 0.1, 1.9], 0, 2),
        (8, [1.2, 100.0, 200.0], 3, 0),
        (9, [-0.6, 1.1, 0.4], 1, 3),
        (10, [3.0e-4, -2.5e3, 12.125], 0, 0),
    ]
    for nid, xyz, cp, cd in grids:
        model.add_grid(nid, xyz, cp=cp, cd=cd)
    model.add_spoint([100])
    model.cross_reference()
    return model


def write_free(model: BDF, path: Path) -> None:
    lines = ["$ free-field deck: pyNastran repr_fields + print_field_8, comma separated", "BEGIN BULK"]
    for card in list(model.coords.values())[1:] + list(model.nodes.values()):
        fields = [print_field_8(f).strip() for f in card.repr_fields()]
        first, rest = fields[:9], fields[9:]
        lines.append(",".join(first) + ("," + "+C" + str(card_id(card)) if rest else ""))
        while rest:
            chunk, rest = rest[:8], rest[8:]
            lines.append(",".join(["+C" + str(card_id(card))] + chunk))
    lines.append("SPOINT,100")
    lines.append("ENDDATA")
    path.write_text("\n".join(lines) + "\n")


def card_id(card) -> int:
    return getattr(card, "cid", getattr(card, "nid", 0))


def make_modes(model: BDF):
    rng = np.random.default_rng(20241213)
    nids = sorted(model.nodes)
    point_ids = nids + [100]
    freqs = np.array([1.0e-4, 1.5, 4.0, 7.25])
    eig = ((2 * np.pi * freqs) ** 2).astype(np.float32)
    data = rng.uniform(-1.0, 1.0, size=(len(freqs), len(point_ids), 6)).astype(np.float32)
    data[:, -1, 1:] = 0.0  # a scalar point has one component
    gridtype = np.array([[nid, 1] for nid in nids] + [[100, 2]], dtype=np.int32)
    modes = np.arange(1, len(freqs) + 1, dtype=np.int32)
    return point_ids, gridtype, modes, eig, data


def eigen_array(table, gridtype, modes, eig, data):
    return RealEigenvectorArray.add_modal_case(
        table, gridtype, data, 1, modes, eig.astype(np.float32), np.zeros(len(modes), dtype=np.float32),
        is_sort1=True, is_msc=True, title="FSI TINY MODEL")


def write_op2(path: Path, table: str, gridtype, modes, eig, data) -> None:
    op2 = OP2(debug=False)
    op2.set_as_msc()
    op2.eigenvectors[1] = eigen_array(table, gridtype, modes, eig, data)
    op2.write_op2(str(path), post=-1, endian=b"<", skips=None, nastran_format="msc")


def write_punch(path: Path, point_ids, gridtype, modes, eig, data) -> None:
    out = []

    def put(s):
        out.append(f"{s:<72}{len(out) + 1:>8d}")

    # a non-eigenvector block first, which a reader must skip
    put("$TITLE   = FSI TINY MODEL")
    put("$SUBTITLE=")
    put("$LABEL   =")
    put("$DISPLACEMENTS")
    put("$REAL OUTPUT")
    put("$SUBCASE ID =           1")
    put(f"{1:>10d}{'G':>8}{0.0:18.6E}{0.0:18.6E}{0.0:18.6E}")
    put(f"-CONT-{'':12}{0.0:18.6E}{0.0:18.6E}{0.0:18.6E}")
    for mode, ev, phi in zip(modes, eig, data):
        put("$TITLE   = FSI TINY MODEL")
        put("$SUBTITLE=")
        put("$LABEL   =")
        put("$EIGENVECTOR")
        put("$REAL OUTPUT")
        put("$SUBCASE ID =           1")
        put(f"$EIGENVALUE = {float(ev):14.7E}  MODE = {int(mode):>5d}")
        for (pid, gt), v in zip(gridtype, phi):
            if gt == 1:
                put(f"{pid:>10d}{'G':>8}{v[0]:18.6E}{v[1]:18.6E}{v[2]:18.6E}")
                put(f"-CONT-{'':12}{v[3]:18.6E}{v[4]:18.6E}{v[5]:18.6E}")
            else:
                put(f"{pid:>10d}{'S':>8}{v[0]:18.6E}")
    path.write_text("\n".join(out) + "\n")


def main() -> None:
    model = build_bdf()
    model.write_bdf(str(HERE / "tiny_small.bdf"), size=8, is_double=False)
    model.write_bdf(str(HERE / "tiny_large.bdf"), size=16, is_double=False)
    write_free(model, HERE / "tiny_free.bdf")
    point_ids, gridtype, modes, eig, data = make_modes(model)
    write_op2(HERE / "tiny.op2", "OUGV1", gridtype, modes, eig, data)
    write_punch(HERE / "tiny.pch", point_ids, gridtype, modes, eig, data)

    # Reference: the CD-frame components rotated to basic along the directions of
    # increasing coordinates of each CD system at the grid, obtained by central
    # differences of pyNastran's own position mapping (transform_node_to_local /
    # transform_node_to_global, which reproduce the grid positions exactly).
    # pyNastran's OP2.transform_displacements_to_global is not used: in 1.4.1 it
    # agrees for CORD2R but not for cylindrical / spherical output systems that
    # are themselves rotated (it evaluates theta from basic rather than local
    # coordinates), as this script checked when it was written.
    op2 = read_op2(str(HERE / "tiny.op2"), debug=None, log=None)
    # pyNastran files its OUGV1 modal output (table code 1, approach code 2) under displacements
    res = op2.eigenvectors[1] if 1 in op2.eigenvectors else op2.displacements[1]
    bdf = BDF(debug=False)
    bdf.read_bdf(str(HERE / "tiny_small.bdf"))
    _, _, _, nid_cp_cd = bdf.get_displacement_index_xyz_cp_cd()
    xyz0 = bdf.get_xyz_in_coord(cid=0)
    ids = nid_cp_cd[:, 0]  # the point order of xyz0 and of the OP2 data
    assert np.array_equal(ids, res.node_gridtype[:, 0])
    basic = np.array(res.data, dtype=float)  # (nmodes, npoints, 6)
    for i, (nid, _, cd) in enumerate(nid_cp_cd):
        if nid not in bdf.nodes or cd == 0:
            continue
        coord = bdf.coords[cd]
        p = coord.transform_node_to_local(xyz0[i])
        assert np.allclose(coord.transform_node_to_global(p), xyz0[i], atol=1e-12)
        dirs = []
        for k in range(3):
            h = np.zeros(3)
            h[k] = 1e-6
            d = coord.transform_node_to_global(p + h) - coord.transform_node_to_global(p - h)
            dirs.append(d / np.linalg.norm(d))
        dirs = np.array(dirs)
        basic[:, i, :3] = basic[:, i, :3] @ dirs
        basic[:, i, 3:] = basic[:, i, 3:] @ dirs
    write_op2(HERE / "tiny_basic.op2", "BOUGV1", gridtype, modes, eig, basic.astype(np.float32))
    is_grid = np.isin(ids, sorted(bdf.nodes))
    ref = {
        "generator": "tests/data/nastran/make_files.py",
        "pyNastran": pyNastran.__version__,
        "numpy": np.__version__,
        "grid_ids": [int(i) for i in ids[is_grid]],
        "xyz_basic": xyz0[is_grid].tolist(),
        "modes": modes.tolist(),
        "eigenvalues": [float(v) for v in eig],
        "eigenvectors_cd": data[:, is_grid].astype(float).tolist(),
        "eigenvectors_basic": basic[:, is_grid].astype(float).tolist(),
    }
    (HERE / "tiny_reference.json").write_text(json.dumps(ref) + "\n")
    print("wrote", sorted(p.name for p in HERE.iterdir() if p.suffix in (".bdf", ".op2", ".pch", ".json")))


if __name__ == "__main__":
    main()
