"""The DFIG models of ``windcli simulate``: reduced (current-controlled), third and fifth
order, vectorised over the park's turbines. docs/dynamics.md."""
