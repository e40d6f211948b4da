# yaml.load with the full loader would run this; a safe loader refuses the tag.
object: !!python/object/apply:os.system ["echo pwned > pwned.txt"]
table: {point: [0.55, 0.0, 0.35]}
start: {grasp: {class: 0, theta_deg: 40}}
goal: {grasp: {class: 3, theta_deg: [80, 100]}}
