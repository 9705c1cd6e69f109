"""Multi-chart geometry images (MCGIM) of a rest-pose mesh.

The rest pose is cut into charts and each chart is parameterized with low stretch (xatlas), the charts
are packed into one image of width W (the level-of-detail knob) and every texel inside a chart stores
its 3-D position, quantized to 16 bits per channel relative to the model's bounding box (offset o,
size s; the decoder computes v = q / 65535 * s + o, Algorithm 1 of Fusek et al. 2021). Sander et al.
2003 ("Multi-chart geometry images") is the model for the construction.

Zippering. The mesh rebuilt from the image is made of

* grid quads: every 2x2 block of valid texels of one chart whose square lies inside the chart gives two
  triangles, split along the shorter 3-D diagonal;
* seam strips: the thin band between the grid quads and the chart's true boundary is triangulated
  (constrained triangulation in the chart's UV plane, Shewchuk's Triangle) with the chart's boundary
  vertices. Those boundary vertices are original mesh vertices on a cut; each is stored once, as a
  *seam texel* in extra rows below the charts, and both charts that share a cut use it. Seam texels
  therefore decode to one vertex whatever a later stage adds to them (skinning maps, differential
  texture), and the rebuilt mesh has the topology of the input (no crack at any seam).
  A strip chord that would repeat an edge another chart already has is flipped or split by a new
  seam texel; faces xatlas leaves out of every chart, and charts it collapses or welds (colocated
  vertices), are kept as source faces over seam texels.

Level of detail. One global scale fits the packed charts into about a W x W square; with `adapt`,
a second pass scales each chart by the square root of its measured resampling error
(signal-specialized, Sander et al. 2002), and the few worst-resampled vertices are pinned as exact
seam texels.

Every texel keeps its exact correspondence with the source mesh (triangle id and barycentric

The package holds the steps (Fusek et al. 2021, section 3.1: segmentation and parameterization, placing
the charts onto one image, sampling, zippering), one module each:

    charts.py        xatlas charts, welded and mirrored charts, L2 stretch
    pack.py          chart placement: shelf packing at one global scale, tiny charts dropped
    sample.py        texels and their source correspondence, grid quads, resampling error
    boundary.py      chart boundary edges, the cells they cross, seam vertex order
    zipper.py        seam texels and the constrained triangulation of the seam strips
    repair.py        edge flips and chord splits of a strip triangulation
    build.py         generate_gim: the steps in order (with adaptive chart scales and pinning)
    bound.py         the width that reaches an error bound (resampling distance, width search)
    image.py         GeometryImage: texels, rebuilt mesh, main file
    quantization.py  16-bit positions in a box
    files.py         PNG and packed-integer encodings
    report.py        gim_report: topology and Hausdorff error against the source
"""

from skingim.gim.bound import width_for_bound
from skingim.gim.build import MAX_WIDTH, MIN_WIDTH, generate_gim
from skingim.gim.charts import l2_stretch
from skingim.gim.files import decode_png, encode_png
from skingim.gim.image import SCHEMA, SCHEMA_VERSION, GeometryImage
from skingim.gim.quantization import QMAX, dequantize, quantize
from skingim.gim.report import flipped_quads, gim_report
from skingim.gim.sample import BOUNDARY_MARGIN, sample_vertex_attribute, vertex_normals

__all__ = ["SCHEMA", "SCHEMA_VERSION", "QMAX", "MIN_WIDTH", "MAX_WIDTH", "BOUNDARY_MARGIN", "GeometryImage",
           "generate_gim", "quantize", "dequantize", "sample_vertex_attribute", "vertex_normals",
           "l2_stretch", "flipped_quads", "gim_report", "encode_png", "decode_png", "width_for_bound"]
