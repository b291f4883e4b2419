"""What the park can offer at the grid connection: the P-Q chart at the PCC (chart), the
turbines' machine capability inside the dispatch (machine), the chart's IPOPT reference
(chart_ipopt) and grid-code requirements with pass/fail (gridcode). docs/capability.md."""
