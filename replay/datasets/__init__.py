"""Training and evaluation data from logs, recording folders and labelled image folders."""
