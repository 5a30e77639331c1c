# Mock PBXN-109 formulations (thesis Ch. 4.2.1, Table 4.1): sucrose replaces RDX.
# solids_loading: mass fraction of solids (sucrose + aluminium) in the mixture.
# additive_content: mass fraction of aluminium powder in the solids.
# Densities in g/cm^3 (Ch. 4.5).
densities_g_cm3:
  binder: 0.907
  sucrose: 1.59
  aluminium: 2.7
formulations:
  "85-00":
    solids_loading: 0.85
    additive_content: 0.00
    preset: "85-00"
  "85-15":
    solids_loading: 0.85
    additive_content: 0.15
    preset: "85-15"
  "85-30":
    solids_loading: 0.85
    additive_content: 0.30
    preset: "85-30"
