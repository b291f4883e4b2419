name: IEA Wind 740-10-MW Reference Offshore Wind Plant with irregular layout (system)
site: !include Site.yaml
wind_farm: !include ROWP_Irregular.yaml
attributes:
  net_AEP: 3429.63
  analyses:
    wake_model:
      name: Jensen
      
