"""Evaluation reports: figures, the HTML page, metrics.json and Table I as Markdown."""
