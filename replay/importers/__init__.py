"""Importers that turn other recordings (ROS bags) into traverse logs."""
