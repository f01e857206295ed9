# The HTTP contract of `slurry serve`. Written in YAML's JSON-compatible flow style, so it
# parses as YAML and, without these comment lines, as JSON (served at /v1/openapi.json).
{
  "openapi": "3.1.0",
  "info": {
    "title": "Slurry job service",
    "version": "1.0.0",
    "description": "Validate DEM–LBM scenarios, run them on a bounded worker pool, follow them, and download their MCAP recordings. Job resources follow OGC API – Processes Part 1 (statusInfo, status values, /results, DELETE to dismiss); errors are RFC 9457 problem details. Every /v1 route takes a bearer token (see securitySchemes); each response carries X-Request-Id."
  },
  "paths": {
    "/healthz": {
      "get": {
        "operationId": "health",
        "summary": "Liveness and queue depth.",
        "responses": {
          "200": {
            "description": "Healthy.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Health"
                }
              }
            }
          }
        },
        "security": []
      }
    },
    "/metrics": {
      "get": {
        "operationId": "metrics",
        "summary": "The service's state and traffic in the OpenMetrics text format (Prometheus): jobs by status, queue depth, running cell updates per second, HTTP requests by route and status with latency histograms, response bytes.",
        "security": [],
        "responses": {
          "200": {
            "description": "The exposition.",
            "content": {
              "application/openmetrics-text": {
                "schema": {
                  "type": "string"
                }
              }
            }
          }
        }
      }
    },
    "/v1/openapi.json": {
      "get": {
        "operationId": "openapi",
        "summary": "This document.",
        "responses": {
          "200": {
            "description": "The OpenAPI document.",
            "content": {
              "application/json": {
                "schema": {
                  "type": "object"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    },
    "/v1/scenarios": {
      "get": {
        "operationId": "listScenarios",
        "summary": "The bundled scenarios.",
        "responses": {
          "200": {
            "description": "Bundled scenarios.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/ScenarioList"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    },
    "/v1/scenarios/{name}": {
      "get": {
        "operationId": "getScenario",
        "summary": "One bundled scenario.",
        "parameters": [
          {
            "name": "name",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string"
            }
          }
        ],
        "responses": {
          "200": {
            "description": "The scenario JSON.",
            "content": {
              "application/json": {
                "schema": {
                  "type": "object"
                }
              }
            }
          },
          "404": {
            "description": "No such scenario.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    },
    "/v1/scenarios/validate": {
      "post": {
        "operationId": "validateScenario",
        "summary": "Validate a scenario and estimate its cost, without running it.",
        "requestBody": {
          "required": true,
          "description": "A scenario (api/scenario.schema.json), SI units.",
          "content": {
            "application/json": {
              "schema": {
                "$ref": "scenario.schema.json"
              },
              "examples": {
                "settling-disk-coarse": {
                  "summary": "A coarse settling disk (about 100 steps)",
                  "value": {
                    "version": 1,
                    "name": "settling-disk-coarse",
                    "description": "The settling disk of Wan & Turek on a coarse grid (50 x 150 cells), 0.16 s: about 100 steps.",
                    "domain": {
                      "width": 0.02,
                      "height": 0.06,
                      "spacing": 0.0004
                    },
                    "fluid": {
                      "density": 1000.0,
                      "viscosity": 1e-05,
                      "collision": "trt",
                      "expected_peak_velocity": 0.057
                    },
                    "time": {
                      "tau": 0.8,
                      "duration": 0.16
                    },
                    "particles": [
                      {
                        "type": "disk",
                        "position": [
                          0.01,
                          0.04
                        ],
                        "radius": 0.00125,
                        "density": 1250.0
                      }
                    ],
                    "coupling": {
                      "method": "imb"
                    },
                    "gravity": [
                      0.0,
                      -9.81
                    ],
                    "output": {
                      "every": 10
                    }
                  }
                }
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "Valid: derived lattice parameters, estimate, warnings.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Validation"
                }
              }
            }
          },
          "400": {
            "description": "Malformed JSON.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "413": {
            "description": "Body over the limit.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "415": {
            "description": "Not sent as Content-Type: application/json.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "422": {
            "description": "Invalid scenario: every issue with its JSON pointer.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    },
    "/v1/jobs": {
      "post": {
        "operationId": "submitJob",
        "summary": "Queue a scenario.",
        "requestBody": {
          "required": true,
          "description": "A scenario (api/scenario.schema.json), SI units.",
          "content": {
            "application/json": {
              "schema": {
                "$ref": "scenario.schema.json"
              },
              "examples": {
                "settling-disk-coarse": {
                  "summary": "A coarse settling disk (about 100 steps)",
                  "value": {
                    "version": 1,
                    "name": "settling-disk-coarse",
                    "description": "The settling disk of Wan & Turek on a coarse grid (50 x 150 cells), 0.16 s: about 100 steps.",
                    "domain": {
                      "width": 0.02,
                      "height": 0.06,
                      "spacing": 0.0004
                    },
                    "fluid": {
                      "density": 1000.0,
                      "viscosity": 1e-05,
                      "collision": "trt",
                      "expected_peak_velocity": 0.057
                    },
                    "time": {
                      "tau": 0.8,
                      "duration": 0.16
                    },
                    "particles": [
                      {
                        "type": "disk",
                        "position": [
                          0.01,
                          0.04
                        ],
                        "radius": 0.00125,
                        "density": 1250.0
                      }
                    ],
                    "coupling": {
                      "method": "imb"
                    },
                    "gravity": [
                      0.0,
                      -9.81
                    ],
                    "output": {
                      "every": 10
                    }
                  }
                }
              }
            }
          }
        },
        "responses": {
          "201": {
            "description": "Queued.",
            "headers": {
              "Location": {
                "schema": {
                  "type": "string"
                },
                "description": "The job's URL."
              }
            },
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/StatusInfo"
                }
              }
            },
            "links": {
              "GetJob": {
                "operationId": "getJob",
                "parameters": {
                  "id": "$response.body#/jobID"
                },
                "description": "The job's status."
              },
              "JobEvents": {
                "operationId": "jobEvents",
                "parameters": {
                  "id": "$response.body#/jobID"
                },
                "description": "Its event stream."
              },
              "JobResults": {
                "operationId": "jobResults",
                "parameters": {
                  "id": "$response.body#/jobID"
                },
                "description": "Its results, once it has ended."
              },
              "GetRecording": {
                "operationId": "getArtifact",
                "parameters": {
                  "id": "$response.body#/jobID",
                  "name": "run.mcap"
                },
                "description": "Its recording, once it has ended."
              }
            }
          },
          "400": {
            "description": "Malformed JSON, or a malformed Idempotency-Key.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "413": {
            "description": "Body over the limit.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "415": {
            "description": "Not sent as Content-Type: application/json.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "422": {
            "description": "Invalid scenario; or an Idempotency-Key used before with another body.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "503": {
            "description": "Queue full or shutting down.",
            "headers": {
              "Retry-After": {
                "schema": {
                  "type": "integer"
                },
                "description": "Seconds."
              }
            },
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "429": {
            "$ref": "#/components/responses/TooManyRequests"
          }
        },
        "parameters": [
          {
            "name": "Idempotency-Key",
            "in": "header",
            "required": false,
            "schema": {
              "type": "string",
              "minLength": 1,
              "maxLength": 255,
              "pattern": "^[!-~]+$"
            },
            "description": "draft-ietf-httpapi-idempotency-key-header: a repeated key with the same body returns what the first request made (201), with another body 422; keys are per principal and kept 24 h."
          }
        ]
      },
      "get": {
        "operationId": "listJobs",
        "summary": "Jobs, newest first.",
        "parameters": [
          {
            "name": "status",
            "in": "query",
            "schema": {
              "$ref": "#/components/schemas/Status"
            }
          },
          {
            "name": "limit",
            "in": "query",
            "schema": {
              "type": "integer",
              "minimum": 1,
              "maximum": 1000,
              "default": 50
            }
          },
          {
            "name": "offset",
            "in": "query",
            "schema": {
              "type": "integer",
              "minimum": 0,
              "default": 0,
              "maximum": 9223372036854775807
            }
          }
        ],
        "responses": {
          "200": {
            "description": "A page of jobs.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/JobList"
                }
              }
            }
          },
          "400": {
            "description": "Bad filter.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    },
    "/v1/jobs/{id}": {
      "get": {
        "operationId": "getJob",
        "summary": "A job's status.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "format": "uuid"
            },
            "description": "Job id (UUIDv7)."
          }
        ],
        "responses": {
          "200": {
            "description": "Status.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/StatusInfo"
                }
              }
            }
          },
          "404": {
            "description": "No such job.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      },
      "delete": {
        "operationId": "dismissJob",
        "summary": "Cancel a queued or running job, or remove an ended one with its files.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "format": "uuid"
            },
            "description": "Job id (UUIDv7)."
          }
        ],
        "responses": {
          "200": {
            "description": "A queued job, now dismissed.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/StatusInfo"
                }
              }
            }
          },
          "202": {
            "description": "A running job: it stops at its next reported step; its recording ends cleanly there.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/StatusInfo"
                }
              }
            }
          },
          "204": {
            "description": "An ended job, removed with its files."
          },
          "404": {
            "description": "No such job.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          }
        }
      }
    },
    "/v1/jobs/{id}/events": {
      "get": {
        "operationId": "jobEvents",
        "summary": "Server-Sent Events: status, progress (at most 4 a second), warning, and a final done. Resumable with Last-Event-ID.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "format": "uuid"
            },
            "description": "Job id (UUIDv7)."
          },
          {
            "name": "Last-Event-ID",
            "in": "header",
            "schema": {
              "type": "string",
              "pattern": "^[0-9]+$"
            },
            "description": "Resume after this event id (a decimal integer). Whatever it is, the stream of a job that has ended ends with its done event."
          }
        ],
        "responses": {
          "200": {
            "description": "The event stream (text/event-stream): each event has an id (a decimal integer, increasing), a type and JSON data: status {status, message}; progress {progress, step, steps, sim_time_s, mlups, eta_s (seconds still to go, null until the run has gone on for half a second)}; warning {level, subsystem, message, sim_time_s}; done {status, message}, always last once the job has ended.",
            "content": {
              "text/event-stream": {
                "schema": {
                  "type": "object",
                  "required": [
                    "event",
                    "data"
                  ],
                  "properties": {
                    "id": {
                      "type": "string",
                      "pattern": "^[0-9]+$"
                    },
                    "event": {
                      "enum": [
                        "status",
                        "progress",
                        "warning",
                        "done"
                      ]
                    },
                    "data": {
                      "type": "string",
                      "contentMediaType": "application/json"
                    }
                  }
                }
              }
            }
          },
          "404": {
            "description": "No such job.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "400": {
            "description": "Last-Event-ID is not a decimal integer.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          }
        }
      }
    },
    "/v1/jobs/{id}/results": {
      "get": {
        "operationId": "jobResults",
        "summary": "Links to the artifacts, a viewer deep link, and the run summary.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "format": "uuid"
            },
            "description": "Job id (UUIDv7)."
          }
        ],
        "responses": {
          "200": {
            "description": "Results.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Results"
                }
              }
            }
          },
          "404": {
            "description": "No such job.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "409": {
            "description": "The job has not ended.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "410": {
            "$ref": "#/components/responses/Gone"
          }
        }
      }
    },
    "/v1/jobs/{id}/artifacts/{name}": {
      "get": {
        "operationId": "getArtifact",
        "summary": "run.mcap (application/vnd.mcap), layout.json (a Lichtblick/Foxglove layout made for the scene) or summary.json, once the job has ended. Range requests (single range) get 206; never compressed.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "format": "uuid"
            },
            "description": "Job id (UUIDv7)."
          },
          {
            "name": "name",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "enum": [
                "run.mcap",
                "layout.json",
                "summary.json"
              ]
            }
          },
          {
            "name": "Range",
            "in": "header",
            "schema": {
              "type": "string"
            },
            "description": "bytes=a-b"
          },
          {
            "name": "access",
            "in": "query",
            "required": false,
            "schema": {
              "type": "string"
            },
            "description": "A signed link's signature (see signedLink)."
          }
        ],
        "responses": {
          "200": {
            "description": "The whole file, with Accept-Ranges, Content-Length and ETag.",
            "content": {
              "application/vnd.mcap": {
                "schema": {
                  "type": "string",
                  "contentEncoding": "binary"
                }
              },
              "application/json": {
                "schema": {
                  "type": "object"
                }
              }
            }
          },
          "206": {
            "description": "The requested range, with Content-Range (run.mcap only: summary.json and layout.json are always sent whole, Accept-Ranges: none).",
            "content": {
              "application/vnd.mcap": {
                "schema": {
                  "type": "string",
                  "contentEncoding": "binary"
                }
              }
            }
          },
          "404": {
            "description": "No such job or artifact.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "409": {
            "description": "The job has not ended.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "416": {
            "description": "Range not satisfiable."
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "410": {
            "$ref": "#/components/responses/Gone"
          }
        },
        "security": [
          {
            "bearer": []
          },
          {
            "signedLink": []
          }
        ]
      },
      "head": {
        "operationId": "headArtifact",
        "summary": "Headers of an artifact.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "format": "uuid"
            },
            "description": "Job id (UUIDv7)."
          },
          {
            "name": "name",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "enum": [
                "run.mcap",
                "layout.json",
                "summary.json"
              ]
            }
          },
          {
            "name": "access",
            "in": "query",
            "required": false,
            "schema": {
              "type": "string"
            },
            "description": "A signed link's signature (see signedLink)."
          }
        ],
        "responses": {
          "200": {
            "description": "Headers only."
          },
          "404": {
            "description": "No such job or artifact."
          },
          "409": {
            "description": "The job has not ended."
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "410": {
            "$ref": "#/components/responses/Gone"
          }
        },
        "security": [
          {
            "bearer": []
          },
          {
            "signedLink": []
          }
        ]
      }
    },
    "/v1/sweeps": {
      "post": {
        "operationId": "createSweep",
        "summary": "Run a scenario over the product of varied settings: one job per point, all queued or none; the same plan, references and files as `slurry sweep`.",
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/SweepRequest"
              },
              "examples": {
                "two-spacings": {
                  "summary": "The coarse settling disk at two spacings",
                  "value": {
                    "scenario": {
                      "version": 1,
                      "name": "settling-disk-coarse",
                      "description": "The settling disk of Wan & Turek on a coarse grid (50 x 150 cells), 0.16 s: about 100 steps.",
                      "domain": {
                        "width": 0.02,
                        "height": 0.06,
                        "spacing": 0.0004
                      },
                      "fluid": {
                        "density": 1000.0,
                        "viscosity": 1e-05,
                        "collision": "trt",
                        "expected_peak_velocity": 0.057
                      },
                      "time": {
                        "tau": 0.8,
                        "duration": 0.16
                      },
                      "particles": [
                        {
                          "type": "disk",
                          "position": [
                            0.01,
                            0.04
                          ],
                          "radius": 0.00125,
                          "density": 1250.0
                        }
                      ],
                      "coupling": {
                        "method": "imb"
                      },
                      "gravity": [
                        0.0,
                        -9.81
                      ],
                      "output": {
                        "every": 10
                      }
                    },
                    "vary": [
                      {
                        "key": "domain.spacing",
                        "values": [
                          0.0004,
                          0.0005
                        ]
                      }
                    ]
                  }
                }
              }
            }
          }
        },
        "responses": {
          "201": {
            "description": "Planned and queued.",
            "headers": {
              "Location": {
                "schema": {
                  "type": "string"
                },
                "description": "The sweep's URL."
              }
            },
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/SweepStatus"
                }
              }
            },
            "links": {
              "GetSweep": {
                "operationId": "getSweep",
                "parameters": {
                  "id": "$response.body#/sweepID"
                },
                "description": "The sweep's status."
              },
              "GetSweepReport": {
                "operationId": "getSweepArtifact",
                "parameters": {
                  "id": "$response.body#/sweepID",
                  "name": "sweep.json"
                },
                "description": "Its report, once every job has ended."
              }
            }
          },
          "400": {
            "description": "Malformed JSON, or a malformed Idempotency-Key.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "413": {
            "description": "Body over the limit.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "415": {
            "description": "Not sent as Content-Type: application/json.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "422": {
            "description": "Invalid request: base scenario (pointers under /scenario), axes (/vary/N), reference or targets; or an Idempotency-Key used before with another body.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "503": {
            "description": "The queue has no room for every point (nothing was queued), or shutting down.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            },
            "headers": {
              "Retry-After": {
                "schema": {
                  "type": "integer"
                },
                "description": "Seconds."
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "429": {
            "$ref": "#/components/responses/TooManyRequests"
          }
        },
        "parameters": [
          {
            "name": "Idempotency-Key",
            "in": "header",
            "required": false,
            "schema": {
              "type": "string",
              "minLength": 1,
              "maxLength": 255,
              "pattern": "^[!-~]+$"
            },
            "description": "draft-ietf-httpapi-idempotency-key-header: a repeated key with the same body returns what the first request made (201), with another body 422; keys are per principal and kept 24 h."
          }
        ]
      }
    },
    "/v1/sweeps/{id}": {
      "get": {
        "operationId": "getSweep",
        "summary": "A sweep's state and its points' jobs.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string"
            }
          }
        ],
        "responses": {
          "200": {
            "description": "The sweep.",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/SweepStatus"
                }
              }
            }
          },
          "404": {
            "description": "No such sweep.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    },
    "/v1/sweeps/{id}/artifacts/{name}": {
      "get": {
        "operationId": "getSweepArtifact",
        "summary": "A sweep's files, made from its jobs' summaries once every job has ended: sweep.json, sweep.csv, tradeoff.svg, sweep.md.",
        "parameters": [
          {
            "name": "id",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string"
            }
          },
          {
            "name": "name",
            "in": "path",
            "required": true,
            "schema": {
              "type": "string",
              "enum": [
                "sweep.json",
                "sweep.csv",
                "tradeoff.svg",
                "sweep.md"
              ]
            }
          }
        ],
        "responses": {
          "200": {
            "description": "The file.",
            "content": {
              "application/json": {
                "schema": {
                  "type": "object"
                }
              },
              "text/csv": {
                "schema": {
                  "type": "string"
                }
              },
              "image/svg+xml": {
                "schema": {
                  "type": "string"
                }
              },
              "text/markdown": {
                "schema": {
                  "type": "string"
                }
              }
            }
          },
          "404": {
            "description": "No such sweep or file.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "409": {
            "description": "Some of the sweep's jobs have not ended.",
            "content": {
              "application/problem+json": {
                "schema": {
                  "$ref": "#/components/schemas/Problem"
                }
              }
            }
          },
          "401": {
            "$ref": "#/components/responses/Unauthorized"
          }
        }
      }
    }
  },
  "components": {
    "schemas": {
      "Status": {
        "type": "string",
        "enum": [
          "accepted",
          "running",
          "successful",
          "failed",
          "dismissed"
        ]
      },
      "Link": {
        "type": "object",
        "required": [
          "href",
          "rel",
          "type"
        ],
        "properties": {
          "href": {
            "type": "string"
          },
          "rel": {
            "type": "string"
          },
          "type": {
            "type": "string"
          },
          "title": {
            "type": "string"
          }
        }
      },
      "Estimate": {
        "type": "object",
        "required": [
          "steps",
          "cells",
          "particles",
          "memory_bytes",
          "cell_updates",
          "expected_wall_time_s",
          "assumed_mlups"
        ],
        "properties": {
          "steps": {
            "type": "integer"
          },
          "cells": {
            "type": "integer"
          },
          "particles": {
            "type": "integer"
          },
          "memory_bytes": {
            "type": "integer",
            "description": "Lattice memory [bytes]."
          },
          "cell_updates": {
            "type": "integer"
          },
          "expected_wall_time_s": {
            "type": "number",
            "description": "Cell updates at the estimate's speed (assumed_mlups) [s]."
          },
          "expected_wall_time_range_s": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": 2,
            "maxItems": 2,
            "description": "How long it may take, shortest and longest [s]: an assumed speed's time halved and doubled; a measured one's from the fastest to the slowest of the jobs it rests on, at least 1.25 times either way."
          },
          "assumed_mlups": {
            "type": "number",
            "description": "The speed the estimate uses [MLUPS]: with basis measured, the median of this service's newest successful jobs of the same class (at most 20); with basis assumed, what the 2-core development machine reaches for the class."
          },
          "class": {
            "type": "string",
            "description": "The kind of scene speeds are measured for: fluid, ibm, fixed-bed or moving-imb, then -f64 or -f32 (the storage float)."
          },
          "basis": {
            "type": "string",
            "enum": ["assumed", "measured"],
            "description": "What the speed rests on."
          },
          "basis_detail": {
            "type": "string",
            "description": "The same, in words."
          },
          "measured_jobs": {
            "type": "integer",
            "minimum": 1,
            "description": "How many jobs a measured speed rests on."
          }
        }
      },
      "StatusInfo": {
        "type": "object",
        "required": [
          "jobID",
          "processID",
          "type",
          "status",
          "message",
          "progress",
          "created",
          "updated",
          "links",
          "lattice",
          "estimate"
        ],
        "properties": {
          "jobID": {
            "type": "string"
          },
          "processID": {
            "const": "slurry-run"
          },
          "type": {
            "const": "process"
          },
          "status": {
            "$ref": "#/components/schemas/Status"
          },
          "message": {
            "type": "string"
          },
          "progress": {
            "type": "integer",
            "minimum": 0,
            "maximum": 100
          },
          "created": {
            "type": "string",
            "format": "date-time"
          },
          "started": {
            "type": "string",
            "format": "date-time"
          },
          "finished": {
            "type": "string",
            "format": "date-time"
          },
          "updated": {
            "type": "string",
            "format": "date-time"
          },
          "name": {
            "type": "string"
          },
          "lattice": {
            "type": "object",
            "description": "Derived lattice parameters (nx, ny, h, dt, tau, steps, mach_max, …)."
          },
          "estimate": {
            "$ref": "#/components/schemas/Estimate"
          },
          "links": {
            "type": "array",
            "items": {
              "$ref": "#/components/schemas/Link"
            }
          },
          "warnings": {
            "type": "array",
            "description": "Once the job has ended: the warnings its run raised while it ran (absent when none), as in its summary.json.",
            "items": {
              "type": "object",
              "required": [
                "origin",
                "pointer",
                "severity",
                "message",
                "kind",
                "count",
                "first_step"
              ],
              "properties": {
                "origin": {
                  "const": "run"
                },
                "pointer": {
                  "type": "string",
                  "description": "JSON pointer of the scenario key that cures it."
                },
                "severity": {
                  "const": "warning"
                },
                "message": {
                  "type": "string",
                  "description": "The first occurrence."
                },
                "kind": {
                  "enum": [
                    "mach",
                    "overlap",
                    "ibm_unconverged"
                  ]
                },
                "count": {
                  "type": "integer",
                  "minimum": 1,
                  "description": "Reported frames on which it held (Mach: monitor checks; IBM: every unconverged step)."
                },
                "first_step": {
                  "type": "integer",
                  "minimum": 0
                }
              }
            }
          },
          "owner": {
            "type": "string",
            "description": "The principal the job belongs to."
          },
          "expired": {
            "type": "string",
            "format": "date-time",
            "description": "When retention removed the job's files."
          }
        }
      },
      "JobList": {
        "type": "object",
        "required": [
          "jobs",
          "total",
          "links"
        ],
        "properties": {
          "jobs": {
            "type": "array",
            "items": {
              "$ref": "#/components/schemas/StatusInfo"
            }
          },
          "total": {
            "type": "integer"
          },
          "links": {
            "type": "array",
            "items": {
              "$ref": "#/components/schemas/Link"
            }
          }
        }
      },
      "Validation": {
        "type": "object",
        "required": [
          "valid",
          "lattice",
          "estimate",
          "warnings"
        ],
        "properties": {
          "valid": {
            "const": true
          },
          "lattice": {
            "type": "object"
          },
          "estimate": {
            "$ref": "#/components/schemas/Estimate"
          },
          "warnings": {
            "type": "array",
            "items": {
              "type": "object"
            }
          }
        }
      },
      "Results": {
        "type": "object",
        "required": [
          "jobID",
          "status",
          "message",
          "links",
          "summary"
        ],
        "properties": {
          "jobID": {
            "type": "string"
          },
          "status": {
            "$ref": "#/components/schemas/Status"
          },
          "message": {
            "type": "string"
          },
          "links": {
            "type": "array",
            "items": {
              "$ref": "#/components/schemas/Link"
            }
          },
          "viewer": {
            "type": [
              "object",
              "null"
            ],
            "description": "Deep links that open run.mcap in Foxglove or Lichtblick (ds=remote-file; Lichtblick 1.28 or later also applies the layout, layoutUrl=), the recording's and the layout's URLs (url, layout) and how to load the layout by hand (layoutHelp)."
          },
          "summary": {
            "type": [
              "object",
              "null"
            ],
            "description": "The run summary."
          }
        }
      },
      "ScenarioList": {
        "type": "object",
        "required": [
          "scenarios"
        ],
        "properties": {
          "scenarios": {
            "type": "array",
            "items": {
              "type": "object",
              "required": [
                "name",
                "links"
              ],
              "properties": {
                "name": {
                  "type": "string"
                },
                "description": {
                  "type": [
                    "string",
                    "null"
                  ]
                },
                "links": {
                  "type": "array",
                  "items": {
                    "$ref": "#/components/schemas/Link"
                  }
                }
              }
            }
          }
        }
      },
      "Health": {
        "type": "object",
        "required": [
          "status",
          "workers",
          "queued"
        ],
        "properties": {
          "status": {
            "const": "ok"
          },
          "workers": {
            "type": "integer"
          },
          "queued": {
            "type": "integer"
          }
        }
      },
      "Problem": {
        "type": "object",
        "required": [
          "type",
          "title",
          "status",
          "detail"
        ],
        "properties": {
          "type": {
            "type": "string"
          },
          "title": {
            "type": "string"
          },
          "status": {
            "type": "integer"
          },
          "detail": {
            "type": "string"
          },
          "errors": {
            "type": "array",
            "description": "Validation issues (422).",
            "items": {
              "type": "object",
              "required": [
                "pointer",
                "detail"
              ],
              "properties": {
                "pointer": {
                  "type": "string",
                  "description": "JSON pointer (RFC 6901) of the field."
                },
                "detail": {
                  "type": "string"
                },
                "value": {},
                "allowed": {
                  "type": [
                    "string",
                    "null"
                  ]
                }
              }
            }
          },
          "requestId": {
            "type": "string",
            "description": "The request's id, as in its X-Request-Id response header and the service's log."
          }
        }
      },
      "SweepRequest": {
        "type": "object",
        "required": [
          "scenario",
          "vary"
        ],
        "additionalProperties": false,
        "properties": {
          "scenario": {
            "description": "The base scenario (api/scenario.schema.json), or the name of a bundled scenario.",
            "oneOf": [
              {
                "$ref": "scenario.schema.json"
              },
              {
                "type": "string",
                "description": "The name of a bundled scenario (GET /v1/scenarios); the served document lists them."
              }
            ]
          },
          "vary": {
            "type": "array",
            "minItems": 1,
            "description": "Varied keys in order; the points are their cartesian product, the last varying fastest (at most 1000).",
            "items": {
              "type": "object",
              "required": [
                "key",
                "values"
              ],
              "additionalProperties": false,
              "properties": {
                "key": {
                  "type": "string",
                  "description": "Dotted scenario key, e.g. domain.spacing."
                },
                "values": {
                  "type": "array",
                  "minItems": 1,
                  "items": {}
                }
              }
            }
          },
          "reference": {
            "type": "string",
            "enum": [
              "auto",
              "poiseuille",
              "sangani-acrivos",
              "ergun",
              "wan-turek",
              "finest"
            ],
            "default": "auto"
          },
          "targets": {
            "type": [
              "array",
              "null"
            ],
            "items": {
              "type": "number",
              "exclusiveMinimum": 0
            },
            "description": "Relative errors for the recommendations (default [0.01, 0.05, 0.1])."
          },
          "series": {
            "type": [
              "string",
              "null"
            ],
            "description": "Key naming a point's plot series (default coupling.method if varied, else the first key)."
          }
        }
      },
      "SweepStatus": {
        "type": "object",
        "required": [
          "sweepID",
          "status",
          "created",
          "reference",
          "points",
          "links"
        ],
        "properties": {
          "sweepID": {
            "type": "string"
          },
          "status": {
            "type": "string",
            "enum": [
              "accepted",
              "running",
              "successful",
              "dismissed"
            ],
            "description": "successful once every job has ended (failed runs are results too)."
          },
          "created": {
            "type": "string",
            "format": "date-time"
          },
          "reference": {
            "type": "string"
          },
          "axes": {
            "type": "array"
          },
          "counts": {
            "type": "object",
            "additionalProperties": {
              "type": "integer"
            },
            "description": "Points per state."
          },
          "points": {
            "type": "array",
            "items": {
              "type": "object",
              "required": [
                "index",
                "settings",
                "status"
              ],
              "properties": {
                "index": {
                  "type": "integer"
                },
                "settings": {
                  "type": "object"
                },
                "jobID": {
                  "type": [
                    "string",
                    "null"
                  ]
                },
                "status": {
                  "type": "string",
                  "description": "The job's status, or invalid / skipped for points that do not run."
                },
                "message": {
                  "type": "string"
                }
              }
            }
          },
          "links": {
            "type": "array",
            "items": {
              "$ref": "#/components/schemas/Link"
            }
          }
        }
      }
    },
    "securitySchemes": {
      "bearer": {
        "type": "http",
        "scheme": "bearer",
        "description": "A token made by `slurry token create NAME [--scope read|submit|admin]`. Its name is the principal that owns the jobs and sweeps it makes; read reads its own, submit also submits and cancels, admin sees everyone's and has no quota. Not required when the service runs with --no-auth (loopback only)."
      },
      "signedLink": {
        "type": "apiKey",
        "in": "query",
        "name": "access",
        "description": "A signature from a job's /results viewer link: reads that job's artifacts until it expires (7 days), for viewers that cannot send a header."
      }
    },
    "responses": {
      "Unauthorized": {
        "description": "No bearer token, or one that is unknown, revoked or malformed.",
        "content": {
          "application/problem+json": {
            "schema": {
              "$ref": "#/components/schemas/Problem"
            }
          }
        },
        "headers": {
          "WWW-Authenticate": {
            "schema": {
              "type": "string"
            },
            "description": "Bearer realm=\"slurry\" (RFC 6750)."
          }
        }
      },
      "Forbidden": {
        "description": "The token's scope does not allow this (read tokens cannot submit or cancel).",
        "content": {
          "application/problem+json": {
            "schema": {
              "$ref": "#/components/schemas/Problem"
            }
          }
        }
      },
      "TooManyRequests": {
        "description": "A per-principal quota (queued and running jobs, or their cell updates) is used up.",
        "content": {
          "application/problem+json": {
            "schema": {
              "$ref": "#/components/schemas/Problem"
            }
          }
        },
        "headers": {
          "Retry-After": {
            "schema": {
              "type": "integer"
            },
            "description": "Seconds."
          }
        }
      },
      "Gone": {
        "description": "Retention removed the job's files; its status stays (with expired).",
        "content": {
          "application/problem+json": {
            "schema": {
              "$ref": "#/components/schemas/Problem"
            }
          }
        }
      }
    }
  },
  "security": [
    {
      "bearer": []
    }
  ]
}
