/* skingim MeshLab filter plugin.
 *
 * The filter list, parameters, defaults and the filters' work are defined once, in Python
 * (skingim.filters.FILTERS); this class reads the specs when the plugin is loaded and forwards
 * parameter initialisation and application to Python (python_bridge.h).
 * Method: Fusek et al., "Mesh Animation Compression using Skinning and Multi-chart Displacement
 * Texture", GRAPP 2021.
 */
#ifndef SKINGIM_FILTER_SKINGIM_H
#define SKINGIM_FILTER_SKINGIM_H

#include <common/plugins/interfaces/filter_plugin.h>

#include <QJsonArray>

#include <utility>
#include <vector>

class FilterSkingimPlugin : public QObject, public FilterPlugin
{
	Q_OBJECT
	MESHLAB_PLUGIN_IID_EXPORTER(FILTER_PLUGIN_IID)
	Q_INTERFACES(FilterPlugin)

public:
	FilterSkingimPlugin();

	QString pluginName() const override;
	QString vendor() const override;

	QString filterName(ActionIDType filter) const override;
	QString pythonFilterName(ActionIDType filter) const override;
	QString filterInfo(ActionIDType filter) const override;
	FilterClass getClass(const QAction* a) const override;
	FilterArity filterArity(const QAction* a) const override;
	int getPreConditions(const QAction* a) const override;
	int postCondition(const QAction* a) const override;
	RichParameterList initParameterList(const QAction* a, const MeshModel& m) override;
	RichParameterList initParameterList(const QAction* a, const MeshDocument& md) override;
	std::map<std::string, QVariant> applyFilter(
		const QAction* action,
		const RichParameterList& params,
		MeshDocument& md,
		unsigned int& postConditionMask,
		vcg::CallBackPos* cb) override;

private:
	struct Spec
	{
		QString name;  // pymeshlab name (verb prefix, snake_case)
		QString label; // menu entry
		QString info;  // HTML
		FilterClass cls;
		FilterArity arity;
	};
	std::vector<Spec> specs;
	QString loadError;
	const Spec& spec(ActionIDType id) const;
	void logAdded(const std::vector<std::pair<int, int>>& added);
	void logValues(const QString& filter, const QJsonArray& values);
};

#endif
