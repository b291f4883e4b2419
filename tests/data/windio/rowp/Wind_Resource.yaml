name: IEA Wind 740-10-MW Reference Offshore Wind Plants (energy resource)
wind_resource:
  sector_probability:
    data:
    - 0.06692
    - 0.07626
    - 0.07374
    - 0.06463
    - 0.04696
    - 0.04643
    - 0.07672
    - 0.12233
    - 0.19147
    - 0.10080
    - 0.06927
    - 0.06447
    dims:
    - wind_direction
  turbulence_intensity:
    data:
    - 0.144
    - 0.121
    - 0.106
    - 0.095
    - 0.087
    - 0.081
    - 0.076
    - 0.071
    - 0.068
    - 0.065
    - 0.063
    - 0.060
    - 0.058
    - 0.057
    - 0.055
    - 0.054
    - 0.053
    - 0.052
    - 0.051
    - 0.050
    - 0.049
    - 0.048
    dims:
    - wind_speed
  shear:
    alpha: 0.08
    h_ref: 119
  weibull_a:
    data:
    - 9.08
    - 9.30
    - 9.18
    - 8.89
    - 8.13
    - 8.76
    - 11.38
    - 12.58
    - 12.74
    - 10.80
    - 9.76
    - 9.63
    dims:
    - wind_direction
  weibull_k:
    data:
    - 2.22
    - 2.26
    - 2.28
    - 2.28
    - 2.15
    - 2.11
    - 2.13
    - 2.29
    - 2.43
    - 2.09
    - 2.01
    - 2.01
    dims:
    - wind_direction
  wind_direction:
  - 0.0
  - 30.0
  - 60.0
  - 90.0
  - 120.0
  - 150.0
  - 180.0
  - 210.0
  - 240.0
  - 270.0
  - 300.0
  - 330.0
  wind_speed:
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  - 10
  - 11
  - 12
  - 13
  - 14
  - 15
  - 16
  - 17
  - 18
  - 19
  - 20
  - 21
  - 22
  - 23
  - 24
  - 25
