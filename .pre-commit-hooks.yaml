# pre-commit (https://pre-commit.com) hook: validate changed USD stages with
# `usdrig check` (every pxr.UsdValidation validator plus usdrig's UsdSkel rules).
- id: usdrig-check
  name: usdrig check
  description: Validate USD stages (UsdSkel skinning, animation and stage metadata rules)
  entry: usdrig check
  language: python
  files: \.(usd|usda|usdc|usdz)$
  require_serial: false
