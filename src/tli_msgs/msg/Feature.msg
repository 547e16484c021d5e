# One named candidate feature computed by perception, e.g. a colour descriptor.
#
# Names are chosen by the perception pipeline that produced them; thinking and learning treat them
# as opaque identifiers. A feature may have several components (a colour has several channels).

string name           # feature identifier, unique within one Observation
float64[] values      # components; their count is fixed per name within one run
string[] components   # optional component labels (same length as values, or empty)
string unit           # optional unit of the components, e.g. 'm', 'kg', '1' (dimensionless)
