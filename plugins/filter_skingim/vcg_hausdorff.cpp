/* skingim MeshLab plugin: one-way Hausdorff sampling with the host's vcglib (see vcg_hausdorff.h). */
#include "vcg_hausdorff.h"

#include <common/ml_document/cmesh.h>
#include <vcg/complex/algorithms/point_sampling.h>
#include <vcg/complex/algorithms/update/bounding.h>
#include <vcg/complex/algorithms/update/normal.h>
#include <vcg/complex/allocate.h>

#include <cstring>
#include <exception>
#include <stdexcept>
#include <string>

#define SKINGIM_STR2(x) #x
#define SKINGIM_STR(x) SKINGIM_STR2(x)

namespace {

void fillMesh(CMeshO& m, const double* V, int64_t n, const int32_t* F, int64_t f)
{
	if (n <= 0 || f <= 0)
		throw std::invalid_argument("a mesh with no vertices or no faces");
	vcg::tri::Allocator<CMeshO>::AddVertices(m, size_t(n));
	for (int64_t i = 0; i < n; ++i)
		m.vert[size_t(i)].P() = Point3m(Scalarm(V[3 * i]), Scalarm(V[3 * i + 1]), Scalarm(V[3 * i + 2]));
	vcg::tri::Allocator<CMeshO>::AddFaces(m, size_t(f));
	for (int64_t j = 0; j < f; ++j)
		for (int c = 0; c < 3; ++c) {
			const int32_t v = F[3 * j + c];
			if (v < 0 || v >= n)
				throw std::out_of_range("face index out of range");
			m.face[size_t(j)].V(c) = &m.vert[size_t(v)];
		}
	vcg::tri::UpdateBounding<CMeshO>::Box(m);
	vcg::tri::UpdateNormal<CMeshO>::PerVertexNormalizedPerFaceNormalized(m);
}

} // namespace

extern "C" int skingim_vcg_hausdorff(
	const double* Vs, int64_t ns, const int32_t* Fs, int64_t ms,
	const double* Vt, int64_t nt, const int32_t* Ft, int64_t mt,
	int64_t samplenum, double maxdist, int flags, double* out, char* err, int64_t errlen)
{
	try {
		if (samplenum <= 0 || samplenum > INT32_MAX)
			throw std::invalid_argument("samplenum must lie in [1, 2^31)");
		CMeshO sampled, target;
		fillMesh(sampled, Vs, ns, Fs, ms);
		fillMesh(target, Vt, nt, Ft, mt);
		target.face.EnableMark(); // the closest-face search marks visited faces
		vcg::tri::HausdorffSampler<CMeshO> hs(&target);
		hs.dist_upper_bound = Scalarm(maxdist);
		using Sampling = vcg::tri::SurfaceSampling<CMeshO, vcg::tri::HausdorffSampler<CMeshO>>;
		const int n = int(samplenum);
		if (flags & SKINGIM_SAMPLE_VERT)
			Sampling::VertexUniform(sampled, hs, n);
		if (flags & SKINGIM_SAMPLE_EDGE)
			Sampling::EdgeUniform(sampled, hs, n, false);
		if (flags & SKINGIM_SAMPLE_FACE)
			Sampling::Montecarlo(sampled, hs, n);
		out[0] = double(hs.n_total_samples);
		out[1] = double(hs.getMinDist());
		out[2] = double(hs.getMaxDist());
		out[3] = double(hs.getMeanDist());
		out[4] = double(hs.getRMSDist());
		return 0;
	}
	catch (const std::exception& e) {
		if (err != nullptr && errlen > 0) {
			std::strncpy(err, e.what(), size_t(errlen - 1));
			err[errlen - 1] = '\0';
		}
		return -1;
	}
}

extern "C" const char* skingim_vcg_scalar()
{
	return SKINGIM_STR(MESHLAB_SCALAR);
}
