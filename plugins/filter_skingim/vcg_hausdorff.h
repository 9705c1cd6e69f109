/* skingim MeshLab plugin: one-way Hausdorff sampling with the host's vcglib.
 *
 * The same computation as MeshLab's "Hausdorff Distance" filter (filter_sampling, pymeshlab
 * get_hausdorff_distance): samples on the vertices (VertexUniform), edges (EdgeUniform) and faces
 * (Montecarlo) of the sampled mesh, closest points on the target found by vcg::tri::HausdorffSampler,
 * at the host's scalar precision (float for MeshLab 2025.07, double for 2025.07d). Exported with C
 * linkage so that Python (skingim.metrics) calls it through ctypes: the plugin hands its address to
 * the filters when it runs them in MeshLab, where pymeshlab cannot be imported.
 */
#ifndef SKINGIM_VCG_HAUSDORFF_H
#define SKINGIM_VCG_HAUSDORFF_H

#include <cstdint>

enum SkingimSampleFlags { SKINGIM_SAMPLE_VERT = 1, SKINGIM_SAMPLE_EDGE = 2, SKINGIM_SAMPLE_FACE = 4 };

extern "C" {

/* Samples the mesh (Vs: ns x 3 doubles, Fs: ms x 3 int32) and measures the distance of every sample
 * to the closest point of the target mesh (Vt, Ft); samples farther than maxdist are dropped.
 * out[0..4] = number of samples, min, max, mean, RMS (as MeshLab's filter reports them).
 * Returns 0, or -1 (and a message in err, at most errlen bytes with the terminating 0) on failure. */
__attribute__((visibility("default"))) int skingim_vcg_hausdorff(
	const double* Vs, int64_t ns, const int32_t* Fs, int64_t ms,
	const double* Vt, int64_t nt, const int32_t* Ft, int64_t mt,
	int64_t samplenum, double maxdist, int flags, double* out, char* err, int64_t errlen);

/* "float" or "double": the scalar type of the MeshLab this plugin was built for. */
__attribute__((visibility("default"))) const char* skingim_vcg_scalar();
}

#endif
