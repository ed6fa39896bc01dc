"""The reproduction report: the paper's numbers (paper.py), statistics, figures and tables, assembled into
``outputs/report.md`` by :func:`armrepro.report.document.write_report`."""
