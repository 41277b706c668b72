// File-level metadata of field assets through OpenVDB's MetaMap, driven by
// the key table of metadata_keys.h (format/SPEC.md §6.2, §6.4).
#include <mutex>

#include "haze/format/version.h"
#include "vdb_internal.h"

namespace haze::detail {
namespace {

openvdb::Metadata::Ptr toOpenVdb(const MetadataValue& value) {
    return std::visit(
        [](const auto& v) -> openvdb::Metadata::Ptr {
            using T = std::decay_t<decltype(v)>;
            if constexpr (std::is_same_v<T, Vec3>)
                return openvdb::Metadata::Ptr(new openvdb::Vec3DMetadata(openvdb::Vec3d(v.x, v.y, v.z)));
            else
                return openvdb::Metadata::Ptr(new openvdb::TypedMetadata<T>(v));
        },
        value);
}

/// Converts a metadata value of a type MetadataValue can hold; false otherwise.
bool fromOpenVdb(const openvdb::Metadata& meta, MetadataValue& out) {
    if (auto* b = dynamic_cast<const openvdb::BoolMetadata*>(&meta)) out = b->value();
    else if (auto* i = dynamic_cast<const openvdb::Int32Metadata*>(&meta)) out = i->value();
    else if (auto* l = dynamic_cast<const openvdb::Int64Metadata*>(&meta)) out = l->value();
    else if (auto* f = dynamic_cast<const openvdb::FloatMetadata*>(&meta)) out = f->value();
    else if (auto* d = dynamic_cast<const openvdb::DoubleMetadata*>(&meta)) out = d->value();
    else if (auto* s = dynamic_cast<const openvdb::StringMetadata*>(&meta)) out = s->value();
    else if (auto* v = dynamic_cast<const openvdb::Vec3DMetadata*>(&meta))
        out = Vec3(v->value().x(), v->value().y(), v->value().z());
    else return false;
    return true;
}

std::string versionText(const FileHeader& h) { return std::to_string(h.major) + "." + std::to_string(h.minor); }

/// One key of the table: present (type- and value-checked), absent with a
/// fallback, or a missing required key.
void readKey(const MetadataKey& key, const openvdb::MetaMap& meta, ReadContext& context) {
    const std::string& path = context.path;
    const openvdb::Metadata::ConstPtr base = meta[key.name];
    if (!base) {
        const bool required = key.presence == Presence::Required ||
                              (key.presence == Presence::RequiredForSrf && context.field.kind == FieldKind::SourceRadiance);
        if (required) throw Error(path + ": required metadata " + key.name + " is missing");
        if (key.fallback && key.read) key.read(*key.fallback, context);
        return;
    }
    // Keys of the first version come before the version keys themselves.
    if (key.sinceMajor > kFieldFormatMajorInitial && key.sinceMajor > context.header.major)
        throw Error(path + ": metadata " + key.name + " needs format version " + std::to_string(key.sinceMajor) +
                    ".0 or later (the file says " + versionText(context.header) + ")");
    MetadataValue value;
    if (!fromOpenVdb(*base, value) || !holds(value, key.type))
        throw Error(path + ": metadata " + key.name + " has type " + base->typeName() + ", expected " +
                    metaTypeName(key.type));
    if (key.fixed && std::get<std::string>(value) != key.fixed)
        throw Error(path + ": metadata " + key.name + " = \"" + std::get<std::string>(value) +
                    "\" is not supported (this reader knows \"" + key.fixed + "\")");
    if (key.read) key.read(value, context);
}

} // namespace

void initializeOpenVdb() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

FileHeader readFileMetadata(const openvdb::MetaMap& meta, Field& field, const std::string& path) {
    if (!meta[kKeyFormat])
        throw Error(path + ": not a haze field asset (OpenVDB file without " + std::string(kKeyFormat) + " metadata)");
    FileHeader header;
    ReadContext context{field, header, path};
    for (const MetadataKey& key : metadataKeys()) readKey(key, meta, context);
    for (auto it = meta.beginMeta(); it != meta.endMeta(); ++it) {
        if (isReservedKey(it->first) || !it->second) continue;
        MetadataValue value;
        // Types outside MetadataValue (SPEC §6.4) cannot be carried; they are dropped.
        if (fromOpenVdb(*it->second, value)) field.metadata.extra.emplace(it->first, std::move(value));
    }
    return header;
}

openvdb::MetaMap fileMetadata(const Field& field, const WriteFacts& facts) {
    openvdb::MetaMap meta;
    for (const MetadataKey& key : metadataKeys())
        if (const std::optional<MetadataValue> value = key.write(field, facts)) meta.insertMeta(key.name, *toOpenVdb(*value));
    for (const auto& [key, value] : field.metadata.extra) meta.insertMeta(key, *toOpenVdb(value));
    return meta;
}

} // namespace haze::detail
