# Redocly CLI's rules for docs/openapi.yaml (tests/api/test_openapi.sh).
# The recommended set, every warning an error, with one rule off: the
# project has no public licence page for info.license.url to point at.
extends:
  - recommended-strict
rules:
  info-license-strict: off
