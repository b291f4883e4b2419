"""What the wind gives each turbine: available power Po and minimum deloaded power Pmin
(availability, eqs. (6) and (19)) and wake-aware availability from PyWake (wake)."""
