"""The reproduction of Qian, Zi & Ding (2015): robust ILC vs PD on the CPMMC (docs/model.md s. 7-8).

One job per module, in the order data flows:

* :mod:`.configs` -- the payloads, the controller configurations and the env settings;
* :mod:`.runs` -- running one configuration (PD and the ILC at each payload) into summaries and logs;
* :mod:`.studies` -- the sensitivity table, the slack study and the long run, built from :mod:`.runs`;
* :mod:`.claims` -- the claims the paper makes, checked on a configuration's summary;
* :mod:`.paper_values` and :mod:`.comparison` -- the paper's printed numbers, and each paired with ours;
* :mod:`.text_format`, :mod:`.report_text`, :mod:`.study_findings`, :mod:`.elastic_findings` and
  :mod:`.differences` -- ``report.md``: its number formatting, its sections and tables, the studies'
  findings, the elastic plant beside the rigid one, and where and why our numbers differ from the paper's;
* :mod:`.figures` -- the PNG figures;
* :mod:`.pipeline` -- everything above in one run, into the dict written as ``metrics.json``.

``python -m baselines.reproduce_paper`` is the command line.  The elastic-cable plant is one more
:class:`~.configs.Configuration` (``plant_elastic``, ``cable="elastic"``) whose
:meth:`~.configs.Configuration.env_kwargs` select it; runs, claims, the tables and the figures iterate
over the configurations, and a configuration with a ``rigid_twin`` also gets the elastic section
(:mod:`.elastic_findings`) and its figure beside that twin.
"""
