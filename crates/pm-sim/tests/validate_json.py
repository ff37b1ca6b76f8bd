"""Validates JSON instances against a JSON Schema with the `jsonschema`
package; used by crates/pm-sim/tests/scene.rs to show that Foxglove's
published SceneUpdate schema (tests/foxglove/SceneUpdate.json) rejects a
malformed scene.

Usage: python validate_json.py SCHEMA.json INSTANCES.json

INSTANCES.json is a list of instances. Prints a JSON list with, per
instance, null if it is valid, else the first validation error's message.
"""

import json
import sys

import jsonschema


def main():
    with open(sys.argv[1], encoding="utf-8") as f:
        schema = json.load(f)
    with open(sys.argv[2], encoding="utf-8") as f:
        instances = json.load(f)
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)
    results = []
    for instance in instances:
        error = jsonschema.exceptions.best_match(validator.iter_errors(instance))
        results.append(None if error is None else error.message)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
