"""uam_tools: the `uam` command line, recorder, replay, analysis and plots."""
