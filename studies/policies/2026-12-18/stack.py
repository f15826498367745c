"""Append finished study folders' rows to docs/records/policies/policy_study.csv (replacing any
earlier rows of the same study name)."""
import sys
import pandas as pd
from jaxflock.analysis import policies
p = "docs/records/policies/policy_study.csv"
old = pd.read_csv(p)
new = policies.collect(sys.argv[1:])
old = old[~old["study"].isin(set(new["study"]))]
df = pd.concat([old, new], ignore_index=True)
df.to_csv(p, index=False)
print(len(old), "+", len(new), "rows;", sorted(set(new["study"])))
