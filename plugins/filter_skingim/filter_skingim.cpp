/* skingim MeshLab filter plugin: MeshLab side of the filters specified in skingim.filters. */
#include "filter_skingim.h"

#include "python_bridge.h"
#include "vcg_hausdorff.h"

#include <common/mlexception.h>
#include <vcg/complex/allocate.h>

#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QImage>

#include <cstdint>
#include <cstring>
#include <map>
#include <stdexcept>

namespace {

FilterPlugin::FilterClass classFromName(const QString& name)
{
	static const std::map<QString, FilterPlugin::FilterClass> classes = {
		{"Selection", FilterPlugin::Selection},   {"Cleaning", FilterPlugin::Cleaning},
		{"Remeshing", FilterPlugin::Remeshing},   {"MeshCreation", FilterPlugin::MeshCreation},
		{"Smoothing", FilterPlugin::Smoothing},   {"Quality", FilterPlugin::Quality},
		{"Layer", FilterPlugin::Layer},           {"Normal", FilterPlugin::Normal},
		{"Sampling", FilterPlugin::Sampling},     {"Texture", FilterPlugin::Texture},
		{"PointSet", FilterPlugin::PointSet},     {"Measure", FilterPlugin::Measure},
		{"Polygonal", FilterPlugin::Polygonal},   {"Other", FilterPlugin::Other}};
	auto it = classes.find(name);
	return it == classes.end() ? FilterPlugin::Other : it->second;
}

FilterPlugin::FilterArity arityFromName(const QString& name)
{
	if (name == "none")
		return FilterPlugin::NONE;
	if (name == "fixed")
		return FilterPlugin::FIXED;
	if (name == "variable")
		return FilterPlugin::VARIABLE;
	return FilterPlugin::SINGLE_MESH;
}

QJsonDocument parseJson(const std::string& text)
{
	QJsonParseError err;
	QJsonDocument doc = QJsonDocument::fromJson(QByteArray::fromStdString(text), &err);
	if (doc.isNull())
		throw MLException("skingim: malformed reply from Python: " + err.errorString());
	QJsonObject obj = doc.object();
	if (obj.contains("error"))
		throw MLException(obj.value("error").toString());
	return doc;
}

skingim::PyCallResult call(const char* function, const std::vector<std::string>& args)
{
	try {
		return skingim::callPython(function, args);
	}
	catch (const std::runtime_error& e) {
		throw MLException(QString::fromStdString(e.what()));
	}
}

// Vertices and faces of one layer, compacted (deleted elements skipped), for zero-copy reading in Python.
struct LayerBuffers
{
	std::vector<double> V;  // (n,3)
	std::vector<int32_t> F; // (m,3)
};

void fillBuffers(const CMeshO& cm, LayerBuffers& b)
{
	std::vector<int32_t> remap(cm.vert.size(), -1);
	b.V.reserve(3 * size_t(cm.vn));
	int32_t n = 0;
	for (size_t i = 0; i < cm.vert.size(); ++i) {
		if (cm.vert[i].IsD())
			continue;
		remap[i] = n++;
		for (int c = 0; c < 3; ++c)
			b.V.push_back(double(cm.vert[i].cP()[c]));
	}
	b.F.reserve(3 * size_t(cm.fn));
	for (const auto& f : cm.face) {
		if (f.IsD())
			continue;
		for (int c = 0; c < 3; ++c)
			b.F.push_back(remap[vcg::tri::Index(cm, f.cV(c))]);
	}
}

QJsonObject layerInfo(const MeshDocument& md, const MeshModel& m)
{
	QJsonObject o;
	o["id"] = int(m.id());
	o["name"] = m.label();
	o["visible"] = m.isVisible();
	o["current"] = md.mm() != nullptr && md.mm()->id() == m.id();
	o["n_vertices"] = m.cm.vn;
	o["n_faces"] = m.cm.fn;
	o["bbox_diag"] = double(m.cm.bbox.Diag());
	return o;
}

} // namespace

void FilterSkingimPlugin::logAdded(const std::vector<std::pair<int, int>>& added)
{
	if (added.empty())
		return;
	bool same = true;
	for (const auto& a : added)
		same = same && a == added.front();
	if (same) {
		log("skingim: added %d layer(s) of %d vertices and %d faces each", int(added.size()),
			added.front().first, added.front().second);
		return;
	}
	for (size_t i = 0; i < added.size(); ++i)
		log("skingim: added layer %d of %d: %d vertices, %d faces", int(i + 1), int(added.size()),
			added[i].first, added[i].second);
}

void FilterSkingimPlugin::logValues(const QString& filter, const QJsonArray& values)
{
	// MeshLab's window does not show the values a filter returns (pymeshlab does): the scalar ones
	// go to the log as one line, "name: key value, key value, ...".
	QStringList parts;
	for (const QJsonValue& v : values) {
		QJsonArray t = v.toArray();
		const QString kind = t[1].toString();
		if (kind == "int" || kind == "bool")
			parts << t[0].toString() + " " + t[2].toVariant().toString();
		else if (kind == "float")
			parts << t[0].toString() + " " + QString::number(t[2].toDouble(), 'g', 6);
	}
	if (!parts.isEmpty())
		log("%s: %s", qUtf8Printable(filter), qUtf8Printable(parts.join(", ")));
}

FilterSkingimPlugin::FilterSkingimPlugin()
{
	try {
		QJsonDocument doc = parseJson(call("_meshlab_specs", {}).text);
		for (const QJsonValue& v : doc.object().value("filters").toArray()) {
			QJsonObject o = v.toObject();
			specs.push_back(
				{o["name"].toString(),
				 o["label"].toString(),
				 o["info"].toString(),
				 classFromName(o["meshlab_class"].toString()),
				 arityFromName(o["arity"].toString())});
		}
	}
	catch (const MLException& e) {
		// No filters then; the reason is the first thing a user needs to see.
		loadError = QString("skingim plugin: no filters loaded: ") + e.what();
		qWarning("%s", qUtf8Printable(loadError));
	}
	for (size_t id = 0; id < specs.size(); ++id)
		typeList.push_back(ActionIDType(id));
	for (ActionIDType id : types())
		actionList.push_back(new QAction(filterName(id), this));
}

QString FilterSkingimPlugin::pluginName() const
{
	return "FilterSkingim";
}

QString FilterSkingimPlugin::vendor() const
{
	return "skingim developers";
}

const FilterSkingimPlugin::Spec& FilterSkingimPlugin::spec(ActionIDType id) const
{
	if (id < 0 || size_t(id) >= specs.size())
		throw MLException("skingim: unknown filter id " + QString::number(id));
	return specs[size_t(id)];
}

QString FilterSkingimPlugin::filterName(ActionIDType filter) const
{
	return spec(filter).label;
}

QString FilterSkingimPlugin::pythonFilterName(ActionIDType filter) const
{
	return spec(filter).name;
}

QString FilterSkingimPlugin::filterInfo(ActionIDType filter) const
{
	return spec(filter).info;
}

FilterPlugin::FilterClass FilterSkingimPlugin::getClass(const QAction* a) const
{
	return spec(ID(a)).cls;
}

FilterPlugin::FilterArity FilterSkingimPlugin::filterArity(const QAction* a) const
{
	return spec(ID(a)).arity;
}

int FilterSkingimPlugin::getPreConditions(const QAction* a) const
{
	return spec(ID(a)).arity == NONE ? MeshModel::MM_NONE : MeshModel::MM_FACENUMBER;
}

int FilterSkingimPlugin::postCondition(const QAction*) const
{
	// The filters never modify an existing layer; they add new ones.
	return MeshModel::MM_NONE;
}

RichParameterList FilterSkingimPlugin::initParameterList(const QAction* a, const MeshModel& m)
{
	// Only reached by hosts that know a single mesh; no other layers to offer then.
	MeshDocument md;
	md.addNewMesh(m.cm, m.label(), true);
	return initParameterList(a, md);
}

RichParameterList FilterSkingimPlugin::initParameterList(const QAction* a, const MeshDocument& md)
{
	QJsonArray layers;
	for (const MeshModel& m : md.meshIterator())
		layers.append(layerInfo(md, m));
	QJsonObject ctx;
	ctx["layers"] = layers;
	const std::string ctxText = QJsonDocument(ctx).toJson(QJsonDocument::Compact).toStdString();
	QJsonDocument doc = parseJson(call("_meshlab_parameters", {spec(ID(a)).name.toStdString(), ctxText}).text);

	RichParameterList list;
	for (const QJsonValue& v : doc.object().value("parameters").toArray()) {
		QJsonObject p = v.toObject();
		const QString name = p["name"].toString(), type = p["type"].toString();
		const QString label = p["label"].toString(), tip = p["tooltip"].toString();
		const bool adv = p["advanced"].toBool();
		const QJsonValue def = p["default"];
		if (type == "bool")
			list.addParam(RichBool(name, def.toBool(), label, tip, adv));
		else if (type == "int")
			list.addParam(RichInt(name, def.toInt(), label, tip, adv));
		else if (type == "float")
			list.addParam(RichFloat(name, Scalarm(def.toDouble()), label, tip, adv));
		else if (type == "percentage")
			list.addParam(RichPercentage(
				name, Scalarm(def.toDouble()), Scalarm(p["min"].toDouble()), Scalarm(p["max"].toDouble()),
				label, tip, adv));
		else if (type == "enum") {
			QStringList choices;
			for (const QJsonValue& c : p["choices"].toArray())
				choices << c.toString();
			list.addParam(RichEnum(name, def.toInt(), choices, label, tip, adv));
		}
		else if (type == "string")
			list.addParam(RichString(name, def.toString(), label, tip, adv));
		else if (type == "file_open")
			list.addParam(RichFileOpen(name, def.toString(), QStringList(p["ext"].toString()), label, tip, adv));
		else if (type == "file_save")
			list.addParam(RichFileSave(name, def.toString(), p["ext"].toString(), label, tip, adv));
		else if (type == "mesh")
			list.addParam(RichMesh(name, (unsigned int) def.toInt(), &md, label, tip, adv));
		else
			throw MLException("skingim: parameter " + name + " has unknown type " + type);
	}
	return list;
}

std::map<std::string, QVariant> FilterSkingimPlugin::applyFilter(
	const QAction* action,
	const RichParameterList& params,
	MeshDocument& md,
	unsigned int& postConditionMask,
	vcg::CallBackPos* cb)
{
	const Spec& s = spec(ID(action));

	QJsonObject values;
	for (const RichParameter& p : params) {
		const QString n = p.name();
		if (p.isOfType<RichBool>())
			values[n] = params.getBool(n);
		else if (p.isOfType<RichInt>())
			values[n] = params.getInt(n);
		else if (p.isOfType<RichFloat>())
			values[n] = double(params.getFloat(n));
		else if (p.isOfType<RichPercentage>())
			values[n] = double(params.getAbsPerc(n));
		else if (p.isOfType<RichEnum>())
			values[n] = params.getEnum(n);
		else if (p.isOfType<RichFileOpen>())
			values[n] = params.getOpenFileName(n);
		else if (p.isOfType<RichFileSave>())
			values[n] = params.getSaveFileName(n);
		else if (p.isOfType<RichMesh>())
			values[n] = int(params.getMeshId(n));
		else if (p.isOfType<RichString>())
			values[n] = params.getString(n);
	}

	std::list<LayerBuffers> buffers; // stable addresses
	QJsonArray layers;
	for (const MeshModel& m : md.meshIterator()) {
		buffers.emplace_back();
		fillBuffers(m.cm, buffers.back());
		QJsonObject o = layerInfo(md, m);
		o["n_vertices"] = qint64(buffers.back().V.size() / 3);
		o["n_faces"] = qint64(buffers.back().F.size() / 3);
		o["v_addr"] = QString::number(quintptr(buffers.back().V.data()));
		o["f_addr"] = QString::number(quintptr(buffers.back().F.data()));
		layers.append(o);
	}
	QJsonObject req;
	req["params"] = values;
	req["layers"] = layers;
	req["progress"] = QString::number(quintptr(cb));
	// The host's vcglib Hausdorff sampler, for the filters that measure errors (a MeshLab process
	// cannot import pymeshlab); the bridge hands it to skingim.metrics in the MeshLab GUI.
	req["vcg_hausdorff"] = QString::number(quintptr(&skingim_vcg_hausdorff));
	const std::string reqText = QJsonDocument(req).toJson(QJsonDocument::Compact).toStdString();

	skingim::PyCallResult r = call("_meshlab_apply", {s.name.toStdString(), reqText});
	QJsonObject reply = parseJson(r.text).object();
	buffers.clear();

	for (const QJsonValue& line : reply.value("log").toArray())
		log(line.toString().toStdString());

	// New layers: float64 (n,3) vertices then int32 (m,3) faces, at the given byte offsets of the blob.
	std::vector<std::pair<int, int>> added; // vertices, faces of each new layer as MeshLab holds it
	for (const QJsonValue& v : reply.value("layers").toArray()) {
		QJsonObject o = v.toObject();
		const qint64 n = o["n_vertices"].toVariant().toLongLong(), m = o["n_faces"].toVariant().toLongLong();
		const qint64 vo = o["v_offset"].toVariant().toLongLong(), fo = o["f_offset"].toVariant().toLongLong();
		if (vo < 0 || fo < 0 || vo + n * 24 > qint64(r.blob.size()) || fo + m * 12 > qint64(r.blob.size()))
			throw MLException("skingim: new layer data out of range");
		MeshModel* mm = md.addNewMesh("", o["name"].toString(), true);
		CMeshO& cm = mm->cm;
		vcg::tri::Allocator<CMeshO>::AddVertices(cm, size_t(n));
		const char* vb = r.blob.data() + vo;
		for (qint64 i = 0; i < n; ++i) {
			double p[3];
			std::memcpy(p, vb + 24 * i, 24);
			cm.vert[size_t(i)].P() = Point3m(Scalarm(p[0]), Scalarm(p[1]), Scalarm(p[2]));
		}
		vcg::tri::Allocator<CMeshO>::AddFaces(cm, size_t(m));
		const char* fb = r.blob.data() + fo;
		for (qint64 f = 0; f < m; ++f) {
			int32_t t[3];
			std::memcpy(t, fb + 12 * f, 12);
			for (int c = 0; c < 3; ++c) {
				if (t[c] < 0 || t[c] >= n)
					throw MLException("skingim: new layer face index out of range");
				cm.face[size_t(f)].V(c) = &cm.vert[size_t(t[c])];
			}
		}
		// Optional surface: per-vertex UVs (float64 (n,2), glTF convention, v down) and one texture
		// image (the file's own bytes, decoded by Qt), set as vertex and wedge texture coordinates.
		const qint64 uo = o.contains("uv_offset") ? o["uv_offset"].toVariant().toLongLong() : -1;
		if (uo >= 0) {
			if (uo + n * 16 > qint64(r.blob.size()))
				throw MLException("skingim: new layer UVs out of range");
			mm->updateDataMask(MeshModel::MM_VERTTEXCOORD | MeshModel::MM_WEDGTEXCOORD);
			const char* ub = r.blob.data() + uo;
			for (qint64 i = 0; i < n; ++i) {
				double t[2];
				std::memcpy(t, ub + 16 * i, 16);
				cm.vert[size_t(i)].T().U() = Scalarm(t[0]);
				cm.vert[size_t(i)].T().V() = Scalarm(1.0 - t[1]);
				cm.vert[size_t(i)].T().N() = 0;
			}
			for (qint64 f = 0; f < m; ++f)
				for (int c = 0; c < 3; ++c)
					cm.face[size_t(f)].WT(c) = cm.face[size_t(f)].V(c)->T();
		}
		// The texture as RGBA8 pixels, rows top first (decoded in Python: the host's Qt may lack the
		// image format plugins).
		const qint64 to = o.contains("texture_offset") ? o["texture_offset"].toVariant().toLongLong() : -1;
		const int tw = o["texture_width"].toInt(), th = o["texture_height"].toInt();
		if (to >= 0 && tw > 0 && th > 0) {
			if (to + qint64(tw) * th * 4 > qint64(r.blob.size()))
				throw MLException("skingim: new layer texture out of range");
			QImage img(reinterpret_cast<const uchar*>(r.blob.data() + to), tw, th, tw * 4, QImage::Format_RGBA8888);
			mm->addTexture(o["texture_name"].toString().toStdString(), img.convertToFormat(QImage::Format_ARGB32));
		}
		mm->updateBoxAndNormals();
		added.emplace_back(cm.vn, cm.fn);
	}
	postConditionMask = MeshModel::MM_NONE;
	logAdded(added);

	// Output values: [key, kind, value] triples so ints stay ints.
	std::map<std::string, QVariant> out;
	for (const QJsonValue& v : reply.value("values").toArray()) {
		QJsonArray t = v.toArray();
		const std::string key = t[0].toString().toStdString();
		const QString kind = t[1].toString();
		if (kind == "int")
			out[key] = QVariant(t[2].toVariant().toLongLong() > INT32_MAX ? t[2].toDouble() : QVariant(t[2].toInt()));
		else if (kind == "bool")
			out[key] = QVariant(t[2].toBool());
		else if (kind == "str")
			out[key] = QVariant(t[2].toString());
		else if (kind == "vector") {
			QJsonArray a = t[2].toArray();
			Eigen::VectorXd vec(a.size());
			for (int i = 0; i < a.size(); ++i)
				vec[i] = a[i].toDouble();
			out[key] = QVariant::fromValue(vec);
		}
		else
			out[key] = QVariant(t[2].toDouble());
	}
	logValues(s.name, reply.value("values").toArray());
	return out;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterSkingimPlugin)
