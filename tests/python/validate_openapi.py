"""Validate an OpenAPI document (a JSON file, argv[1]) with the `openapi-spec-validator` package,
as a user's tooling would before generating a client from it: the document against the schema of
its OpenAPI version, every `$ref` resolved, operationIds unique, path parameters declared. Prints
one line per problem and exits 1 if there is any; prints the version validated and exits 0 if not."""
import json
import sys

from openapi_spec_validator import (
    OpenAPIV30SpecValidator,
    OpenAPIV31SpecValidator,
    OpenAPIV32SpecValidator,
)

with open(sys.argv[1], encoding="utf-8") as f:
    spec = json.load(f)
version = str(spec.get("openapi", ""))
validators = {
    "3.0": OpenAPIV30SpecValidator,
    "3.1": OpenAPIV31SpecValidator,
    "3.2": OpenAPIV32SpecValidator,
}
cls = validators.get(version[:3])
if cls is None:
    print(f"openapi = {version!r}: not an OpenAPI 3 version this validator knows")
    sys.exit(1)
problems = []
try:
    for error in cls(spec).iter_errors():
        where = "/".join(str(p) for p in getattr(error, "path", None) or [])
        text = getattr(error, "message", None) or str(error)
        problems.append(f"{type(error).__name__}: {text}" + (f" (at {where})" if where else ""))
except Exception as error:  # an unresolvable `$ref` is raised, not yielded
    # Its text goes on with the whole document: what comes before " within " names the reference.
    problems.append(f"{type(error).__name__}: {str(error).split(' within ')[0][:300]}")
for problem in problems:
    print(problem)
if problems:
    sys.exit(1)
print(f"valid OpenAPI {version}")
