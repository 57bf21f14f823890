"""The user tools: the study, its figures and the demo."""
