"""Study runners: a study file (studies/*.toml) in, tables, figures and checked claims out.

runner (the paper's tables and the study registry), scenario (study files of the scenario
kind), wake_direction (the split against the wind direction). docs/studies.md.
"""
