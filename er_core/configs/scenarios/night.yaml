# Night: low contrast, more background activity, slower and jitterier pixels.
inherit: default
name: night
description: "default site and target at night"
lighting: night
